# Fuzz targets: each file defines LLVMFuzzerTestOneInput over one parser of client bytes.
#  - P3D_FUZZ builds (clang, deploy/fuzz.sh): libFuzzer drives each target; fuzz_corpus_NAME runs
#    its committed corpus once.
#  - every other build links corpus_replay.cc instead, so the corpus is a regression test of the
#    ordinary build too (fuzz_corpus_NAME).
set(p3d_fuzz_corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

add_library(p3d_fuzz_support STATIC in_process_server.cc)
target_include_directories(p3d_fuzz_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_fuzz_support PUBLIC p3d_server p3d_core PkgConfig::HTTPLIB)

# p3d_add_fuzzer(NAME LIBS...): fuzz_NAME from NAME_fuzzer.cc, corpus in corpus/NAME/.
function(p3d_add_fuzzer name)
  set(target fuzz_${name})
  add_executable(${target} ${name}_fuzzer.cc)
  target_link_libraries(${target} PRIVATE ${ARGN} p3d_openmp_wait_policy)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  if(P3D_FUZZ)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    set(replay $<TARGET_FILE:${target}> -runs=0 ${p3d_fuzz_corpus}/${name})
  else()
    target_sources(${target} PRIVATE corpus_replay.cc)
    set(replay $<TARGET_FILE:${target}> ${p3d_fuzz_corpus}/${name})
  endif()
  add_test(NAME fuzz_corpus_${name} COMMAND ${replay})
  set_tests_properties(fuzz_corpus_${name} PROPERTIES LABELS sanitize TIMEOUT 300)
  add_dependencies(sanitize_tests ${target})
endfunction()

p3d_add_fuzzer(image p3d_server p3d_core)
p3d_add_fuzzer(video p3d_core)
p3d_add_fuzzer(job_params p3d_proto)
p3d_add_fuzzer(http_request p3d_fuzz_support)
p3d_add_fuzzer(routes p3d_fuzz_support)
