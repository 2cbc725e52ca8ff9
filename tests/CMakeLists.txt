find_package(GTest REQUIRED)
include(GoogleTest)

# Test executables run from the build tree, so they are told where set-up put the models.
set(p3d_test_assets $ENV{PORTRAIT3D_ASSETS_DIR})
if(NOT p3d_test_assets)
  set(p3d_test_assets ${PROJECT_SOURCE_DIR}/assets)
endif()

# The tests that need no models: the sanitizer build (deploy/test.sh --sanitize) builds this
# target and runs `ctest -L sanitize`.
add_custom_target(sanitize_tests)

# A real PostgreSQL server for the tests of the shared store (tests/support/postgres_cluster.sh):
# ctest starts it before the first test that needs it and stops it after the last.
set(p3d_postgres_state ${PROJECT_BINARY_DIR}/postgres-test.state)
add_test(NAME postgres_start
  COMMAND ${PROJECT_SOURCE_DIR}/tests/support/postgres_cluster.sh start ${p3d_postgres_state})
add_test(NAME postgres_stop
  COMMAND ${PROJECT_SOURCE_DIR}/tests/support/postgres_cluster.sh stop ${p3d_postgres_state})
set_tests_properties(postgres_start PROPERTIES FIXTURES_SETUP postgres TIMEOUT 120)
set_tests_properties(postgres_stop PROPERTIES FIXTURES_CLEANUP postgres)

# p3d_add_test(NAME SOURCES... LIBS ... [SANITIZE] [POSTGRES]): one gtest executable, each case a
# ctest test; SANITIZE puts it in the sanitizer build's set; POSTGRES makes its cases need the
# PostgreSQL fixture (tests/support/test_postgres.h).
function(p3d_add_test name)
  cmake_parse_arguments(ARG "SANITIZE;POSTGRES" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} p3d_openmp_wait_policy GTest::gtest
                        GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    P3D_SOURCE_DIR="${PROJECT_SOURCE_DIR}" P3D_BINARY_DIR="${PROJECT_BINARY_DIR}"
    P3D_POSTGRES_STATE="${p3d_postgres_state}")
  set(properties ENVIRONMENT PORTRAIT3D_ASSETS_DIR=${p3d_test_assets})
  if(ARG_SANITIZE)
    list(APPEND properties LABELS sanitize)
    add_dependencies(sanitize_tests ${name})
  endif()
  if(ARG_POSTGRES)
    list(APPEND properties FIXTURES_REQUIRED postgres)
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       PROPERTIES ${properties})
endfunction()

# tests/ mirrors the source tree; every folder with a CMakeLists.txt is picked up.
file(GLOB_RECURSE p3d_test_lists RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
list(FILTER p3d_test_lists EXCLUDE REGEX "node_modules")
list(SORT p3d_test_lists)
foreach(list_file ${p3d_test_lists})
  get_filename_component(dir ${list_file} DIRECTORY)
  add_subdirectory(${dir})
endforeach()

# One committed .clang-format for the whole tree.
find_program(P3D_CLANG_FORMAT clang-format)
find_program(P3D_GIT git)
if(P3D_CLANG_FORMAT AND P3D_GIT AND EXISTS ${PROJECT_SOURCE_DIR}/.git)
  add_test(NAME source_format
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_format.sh ${P3D_CLANG_FORMAT}
                   ${PROJECT_SOURCE_DIR})
endif()

# deploy/compose.yaml and deploy/k8s/ checked statically against the Dockerfile, the program's
# flags, the README's bench figures and (the core Kubernetes objects) the Kubernetes schemas of
# the pinned kubernetes-models package (Node.js, tests/node; no Docker engine or cluster here).
find_program(P3D_NODE node)
if(P3D_NODE)
  add_test(NAME deploy_manifests
           COMMAND ${P3D_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/deploy_manifests_check.mjs
                   ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy_manifests PROPERTIES TIMEOUT 60)
endif()
