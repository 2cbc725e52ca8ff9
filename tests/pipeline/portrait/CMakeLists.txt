p3d_add_test(portrait_test SOURCES photo_warp_test.cc portrait_stage_test.cc
  LIBS p3d_portrait p3d_geometry p3d_render p3d_face p3d_texture p3d_core)
