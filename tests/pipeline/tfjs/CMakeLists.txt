p3d_add_test(tfjs_graph_model_test SOURCES graph_model_test.cc LIBS p3d_tfjs)

# Parity against @tensorflow/tfjs: the tool runs our runtime, tests/node/tfjs_parity.mjs runs
# tfjs on the same input tensors and compares every output.
add_executable(tfjs_parity_tool tfjs_parity_tool.cc)
target_link_libraries(tfjs_parity_tool PRIVATE p3d_tfjs nlohmann_json::nlohmann_json)
find_program(P3D_NODE node)
if(P3D_NODE)
  add_test(NAME tfjs_parity
           COMMAND ${P3D_NODE} ${PROJECT_SOURCE_DIR}/tests/node/tfjs_parity.mjs
                   --tool $<TARGET_FILE:tfjs_parity_tool>
                   --photos ${PROJECT_SOURCE_DIR}/.deps/test-photos,${PROJECT_SOURCE_DIR}/../shared/data/images/content
                   --work ${CMAKE_CURRENT_BINARY_DIR}/tfjs_parity)
  set_tests_properties(tfjs_parity PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
                       ENVIRONMENT PORTRAIT3D_ASSETS_DIR=${p3d_test_assets})
endif()
p3d_add_test(tfjs_layers_model_test SOURCES layers_model_test.cc LIBS p3d_tfjs nlohmann_json::nlohmann_json)
