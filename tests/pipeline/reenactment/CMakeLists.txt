p3d_add_test(reenactment_test
  SOURCES motion_test.cc mouth_interior_test.cc reenactment_clip_test.cc
  LIBS p3d_reenactment p3d_geometry_core p3d_face p3d_core)
