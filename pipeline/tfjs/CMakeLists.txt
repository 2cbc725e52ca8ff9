add_library(p3d_tfjs graph_model.cc layers_model.cc tf_conventions.cc)
target_link_libraries(p3d_tfjs PUBLIC p3d_core torch PRIVATE nlohmann_json::nlohmann_json)
