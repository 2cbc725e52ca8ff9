# The scoring descriptors (faceres and BlazeFace from the assets).
p3d_add_test(scoring_test SOURCES descriptors_test.cc
  LIBS p3d_scoring p3d_face p3d_texture p3d_render p3d_core)
