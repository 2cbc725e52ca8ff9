# The web app in a real browser (playwright-core drives Debian's chromium, tests/browser has its
# own package-lock.json) against the real `portrait3d serve` and pipeline. Screenshots of each
# step are written to screenshots/ in this build folder and their paths printed.
find_program(P3D_NODE node)
if(P3D_NODE)
  add_test(NAME web_browser
    COMMAND ${P3D_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/web_app_test.mjs $<TARGET_FILE:portrait3d>
            ${PROJECT_SOURCE_DIR}/.deps/test-photos ${CMAKE_CURRENT_BINARY_DIR}/screenshots
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(web_browser PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
    ENVIRONMENT PORTRAIT3D_ASSETS_DIR=${p3d_test_assets})
endif()
