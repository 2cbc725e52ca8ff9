# Tests of the HTTP service over real loopback HTTP.
p3d_add_test(p3d_server_test SANITIZE
  SOURCES server_test.cc
  LIBS p3d_server p3d_core PkgConfig::HTTPLIB)

p3d_add_test(p3d_multipart_form_test SANITIZE
  SOURCES multipart_form_test.cc
  LIBS p3d_server)

# A server process with the fake job function, for kill -9 restart tests and the OpenAPI check.
add_executable(p3d_server_child server_child.cc)
target_include_directories(p3d_server_child PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_server_child PRIVATE p3d_server p3d_core)
set_target_properties(p3d_server_child PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

p3d_add_test(p3d_server_restart_test SANITIZE
  SOURCES server_restart_test.cc
  LIBS p3d_server p3d_core PkgConfig::HTTPLIB)
add_dependencies(p3d_server_restart_test p3d_server_child)

# The Dockerfile, statically, and its runtime package list against the libraries the built
# `portrait3d` links.
p3d_add_test(p3d_dockerfile_test SOURCES dockerfile_test.cc)
add_dependencies(p3d_dockerfile_test portrait3d)

# openapi.yaml is valid OpenAPI 3.1 and real responses match it (Node.js, tests/node).
find_program(P3D_NODE node)
if(P3D_NODE)
  add_test(NAME server_openapi
    COMMAND ${P3D_NODE} ${PROJECT_SOURCE_DIR}/tests/node/openapi_server_check.mjs
            ${PROJECT_SOURCE_DIR}/openapi.yaml $<TARGET_FILE:p3d_server_child>)
  set_tests_properties(server_openapi PROPERTIES TIMEOUT 120 LABELS sanitize)
  add_dependencies(sanitize_tests p3d_server_child)
endif()

# The real `portrait3d serve` and the real pipeline (needs the portrait3d target built).
p3d_add_test(p3d_server_e2e_test
  SOURCES server_e2e_test.cc
  LIBS p3d_core PkgConfig::HTTPLIB)
add_dependencies(p3d_server_e2e_test portrait3d)

# Both job stores against the JobStore interface; PostgreSQL on the suite's own server (whose
# client library also runs the Kubernetes autoscaler's query there).
p3d_add_test(p3d_job_store_test POSTGRES
  SOURCES job_store_test.cc
  LIBS p3d_server p3d_core SQLite::SQLite3 PkgConfig::PQXX)

# The distributed mode: API replicas and worker processes of the real `portrait3d` on one
# PostgreSQL store (the ctest fixture), with kill -9, cancel and drain faults.
p3d_add_test(p3d_cluster_test POSTGRES
  SOURCES cluster_test.cc
  LIBS p3d_core PkgConfig::HTTPLIB)
add_dependencies(p3d_cluster_test portrait3d)

# The web app's files and the API the page relies on (limits, live pictures, event ids).
p3d_add_test(p3d_web_app_test SANITIZE
  SOURCES web_app_test.cc
  LIBS p3d_server p3d_core PkgConfig::HTTPLIB)

# Driving videos and animation jobs over HTTP, in both store modes.
p3d_add_test(p3d_driving_test POSTGRES
  SOURCES driving_test.cc
  LIBS p3d_server p3d_core PkgConfig::HTTPLIB)

# Webhooks (signed calls checked by the npm standardwebhooks reference in a Node receiver) and
# Prefer: wait, in both store modes. Without node the receiver cannot run and the cases skip.
set(p3d_webhook_node "")
if(P3D_NODE)
  set(p3d_webhook_node ${P3D_NODE})
endif()
p3d_add_test(p3d_webhook_test POSTGRES
  SOURCES webhook_test.cc
  LIBS p3d_server p3d_core PkgConfig::HTTPLIB)
target_compile_definitions(p3d_webhook_test PRIVATE P3D_NODE="${p3d_webhook_node}")
