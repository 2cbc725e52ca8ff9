# What results are scored by (identity and style descriptors): a job's result.json and
# `portrait3d eval` use the same measures.
add_library(p3d_scoring descriptors.cc recognition_net.cc)
target_include_directories(p3d_scoring PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_scoring
  PUBLIC p3d_proto p3d_render ${OpenCV_LIBS}
  PRIVATE p3d_face p3d_texture p3d_tfjs p3d_core torch Eigen3::Eigen)
