p3d_add_test(translation_test
  SOURCES evaluation_test.cc landmark_data_test.cc mouth_order_test.cc network_test.cc
          statistics_test.cc translator_test.cc
  LIBS p3d_translation torch)
