add_library(p3d_texture
  feature_net.cc
  graph_features.cc
  identity_term.cc
  keras_features.cc
  state_dict.cc
  strotss.cc
  texture_optimizer.cc
  texture_stage.cc
  image_stylizer.cc
  texture_lookup.cc
)
target_link_libraries(p3d_texture PUBLIC p3d_core p3d_tfjs p3d_render torch ${OpenCV_LIBS} PRIVATE spdlog::spdlog)
