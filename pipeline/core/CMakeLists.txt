# The asset registry is compiled from deploy/assets.tsv, the table set-up installs from.
set(asset_table ${PROJECT_SOURCE_DIR}/deploy/assets.tsv)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${asset_table})
file(STRINGS ${asset_table} asset_lines REGEX "^[^#]")
set(P3D_ASSET_ROWS "")
foreach(line ${asset_lines})
  string(REPLACE "\t" ";" fields "${line}")
  list(LENGTH fields n)
  if(NOT n EQUAL 5)
    message(FATAL_ERROR "deploy/assets.tsv: expected 5 columns in: ${line}")
  endif()
  list(GET fields 0 id)
  list(GET fields 1 source)
  list(GET fields 3 file)
  list(GET fields 4 sha)
  string(APPEND P3D_ASSET_ROWS "    {\"${id}\", \"${source}\", \"${file}\", \"${sha}\"},\n")
endforeach()
configure_file(asset_table.cc.in ${CMAKE_CURRENT_BINARY_DIR}/asset_table.cc @ONLY)

# OpenSSL's libcrypto: SHA-256 of the model files each job verifies (sha256.cc).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(p3d_core
  assets.cc
  comma_list.cc
  correlation.cc
  ${CMAKE_CURRENT_BINARY_DIR}/asset_table.cc
  image_io.cc
  process_setup.cc
  sha256.cc
  torch_profile.cc
  video_io.cc
)
target_include_directories(p3d_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_core
  PUBLIC p3d_proto ${OpenCV_LIBS} spdlog::spdlog
  PRIVATE torch OpenSSL::Crypto)

# Linked into every executable (an object library: a static library would drop the unreferenced
# object): sets libgomp's barrier spin before libgomp starts (openmp_wait_policy.cc).
add_library(p3d_openmp_wait_policy OBJECT openmp_wait_policy.cc)
