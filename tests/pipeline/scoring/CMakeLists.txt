# The scoring descriptors (faceres and BlazeFace from the assets).
p3d_add_test(scoring_test SOURCES descriptors_test.cc recognition_net_test.cc
  LIBS p3d_scoring p3d_face p3d_texture p3d_render p3d_core)
# Parity of the second recogniser against face-api's own implementation (tests/node).
add_executable(recognition_parity_tool recognition_parity_tool.cc)
target_link_libraries(recognition_parity_tool PRIVATE p3d_scoring p3d_core)
target_include_directories(recognition_parity_tool PRIVATE ${PROJECT_SOURCE_DIR})
find_program(P3D_NODE node)
if(P3D_NODE)
  add_test(NAME faceapi_parity
           COMMAND ${P3D_NODE} ${PROJECT_SOURCE_DIR}/tests/node/faceapi_parity.mjs
                   --tool $<TARGET_FILE:recognition_parity_tool>
                   --model ${p3d_test_assets}/faceapi/face_recognition_model-weights_manifest.json
                   --photos ${PROJECT_SOURCE_DIR}/.deps/test-photos
                   --work ${CMAKE_CURRENT_BINARY_DIR}/faceapi_parity)
  set_tests_properties(faceapi_parity PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
                       ENVIRONMENT PORTRAIT3D_ASSETS_DIR=${p3d_test_assets})
endif()
