p3d_add_test(core_tests SANITIZE
  SOURCES sha256_test.cc image_io_test.cc assets_test.cc video_io_test.cc
  LIBS p3d_core)
