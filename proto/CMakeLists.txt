# The wire contract: types and error codes shared by the server and the pipeline.
add_library(p3d_proto
  error.cc
  http_url.cc
  job.cc
  job_resource.cc
)
target_include_directories(p3d_proto PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_proto PUBLIC nlohmann_json::nlohmann_json)
