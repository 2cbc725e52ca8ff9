# The HTTP service. It runs jobs only through the p3d::JobFn it is given (proto/job.h); it uses
# core for image checks and never includes torch. OpenSSL's libcrypto signs webhook calls.
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(p3d_server
  config.cc
  http_api.cc
  job_runner.cc
  json_log.cc
  metrics.cc
  multipart_form.cc
  problem.cc
  server.cc
  store/job_store.cc
  store/postgres_job_store.cc
  store/sqlite_job_store.cc
  web_app.cc
  webhooks/webhook_deliverer.cc
  webhooks/webhook_destination.cc
  webhooks/webhook_signature.cc
)
target_include_directories(p3d_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_server
  PUBLIC p3d_proto nlohmann_json::nlohmann_json spdlog::spdlog
  PRIVATE p3d_core PkgConfig::HTTPLIB PkgConfig::PQXX SQLite::SQLite3 OpenSSL::Crypto Threads::Threads)
