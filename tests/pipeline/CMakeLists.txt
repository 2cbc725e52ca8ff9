# The job-level parts of pipeline/ (the folders below test the stages).
p3d_add_test(likeness_floor_test SOURCES likeness_floor_test.cc
  LIBS p3d_pipeline p3d_geometry p3d_scoring p3d_render p3d_core)
