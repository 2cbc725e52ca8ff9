# The portrait3d executable: every cli/command_*.cc registers one subcommand.
file(GLOB p3d_command_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/command_*.cc)
add_executable(portrait3d main.cc args.cc job_flags.cc ${p3d_command_sources})
target_include_directories(portrait3d PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(portrait3d PRIVATE p3d_openmp_wait_policy)
# Every part library that exists is linked; each command includes what it uses.
foreach(part ${P3D_PIPELINE_PARTS} pipeline evaluation server)
  set(lib p3d_${part})
  if(TARGET ${lib})
    target_link_libraries(portrait3d PRIVATE ${lib})
  endif()
endforeach()
set_target_properties(portrait3d PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
