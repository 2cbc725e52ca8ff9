p3d_add_test(face_tests
  SOURCES face_detector_test.cc head_pose_test.cc identity_descriptor_test.cc landmarks_command_test.cc
  LIBS p3d_face p3d_render p3d_core nlohmann_json::nlohmann_json)
add_dependencies(face_tests portrait3d)
