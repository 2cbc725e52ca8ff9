add_library(p3d_translation
  evaluation.cc
  landmark_data.cc
  landmark_translator.cc
  model_files.cc
  mouth_order.cc
  network.cc
  statistics.cc
  trainer.cc
)
target_link_libraries(p3d_translation
  PUBLIC p3d_core p3d_face Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE torch)
