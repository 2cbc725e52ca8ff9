add_library(p3d_face face_detector.cc head_pose.cc mesh_models.cc mirror.cc)
target_link_libraries(p3d_face
  PUBLIC p3d_core p3d_proto ${OpenCV_LIBS} Eigen3::Eigen
  PRIVATE p3d_tfjs dlib::dlib torch nlohmann_json::nlohmann_json)
