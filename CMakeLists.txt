cmake_minimum_required(VERSION 3.25)
project(portrait3d VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
add_compile_options(-Wall -Wextra)

option(P3D_BUILD_TESTS "Build the test suite" ON)
# Hardening builds (deploy/test.sh --sanitize, deploy/fuzz.sh): every file of ours compiled with
# AddressSanitizer + UndefinedBehaviorSanitizer; P3D_FUZZ (clang) adds libFuzzer's coverage
# instrumentation and builds the fuzz targets of tests/fuzz/ as fuzzers.
option(P3D_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(P3D_FUZZ "Build tests/fuzz targets as libFuzzer fuzzers (clang)" OFF)
# Source-based line coverage (clang) of what the fuzz corpora reach: deploy/fuzz.sh --coverage.
option(P3D_COVERAGE "Build with clang's source-based coverage instrumentation" OFF)
if(P3D_COVERAGE)
  add_compile_options(-fprofile-instr-generate -fcoverage-mapping)
  add_link_options(-fprofile-instr-generate)
endif()
if(P3D_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(P3D_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "P3D_FUZZ needs clang (CXX=clang++-14)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# All dependencies come from Debian packages (deploy/packages.txt).
find_package(Torch REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(dlib REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
# cpp-httplib ships no CMake config; its pkg-config file carries the defines that fix its class
# layout, so every user must link through this target.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)

# Torch's CMake config adds its flags globally via TORCH_CXX_FLAGS; keep them.
set(CMAKE_CXX_FLAGS "${CMAKE_CXX_FLAGS} ${TORCH_CXX_FLAGS}")

# One library per part; the executable sits on top (cli/).
add_subdirectory(proto)
add_subdirectory(pipeline)
add_subdirectory(server)
add_subdirectory(cli)
add_subdirectory(web)

if(P3D_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
