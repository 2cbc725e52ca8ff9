# The person matte on real photos (Robust Video Matting from the assets).
p3d_add_test(person_matte_test SOURCES person_matte_test.cc LIBS p3d_matting p3d_face p3d_core)
# Parity of the matte network in our runtime against @tensorflow/tfjs (tests/node).
add_executable(matte_parity_tool matte_parity_tool.cc)
target_link_libraries(matte_parity_tool PRIVATE p3d_matting p3d_core p3d_openmp_wait_policy
                      nlohmann_json::nlohmann_json)
target_include_directories(matte_parity_tool PRIVATE ${PROJECT_SOURCE_DIR})
find_program(P3D_NODE node)
if(P3D_NODE)
  add_test(NAME matte_parity
           COMMAND ${P3D_NODE} ${PROJECT_SOURCE_DIR}/tests/node/matte_parity.mjs
                   --tool $<TARGET_FILE:matte_parity_tool>
                   --model ${p3d_test_assets}/human-models/rvm.json
                   --photos ${PROJECT_SOURCE_DIR}/.deps/test-photos,${PROJECT_SOURCE_DIR}/../shared/data/images/content
                   --work ${CMAKE_CURRENT_BINARY_DIR}/matte_parity)
  set_tests_properties(matte_parity PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
                       ENVIRONMENT PORTRAIT3D_ASSETS_DIR=${p3d_test_assets})
endif()
