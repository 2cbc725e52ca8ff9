# Quality evaluation of whole stylizations against baselines (`portrait3d eval`): on top of
# the job-level pictures (p3d_pipeline) and every stage.
add_library(p3d_evaluation evaluation.cc likeness_sweep.cc pose_evaluation.cc reenactment_evaluation.cc retrieval.cc)
target_include_directories(p3d_evaluation PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_evaluation
  PUBLIC p3d_proto ${OpenCV_LIBS} nlohmann_json::nlohmann_json
  PRIVATE p3d_pipeline p3d_scoring p3d_core p3d_face p3d_render p3d_geometry p3d_texture p3d_portrait
          p3d_reenactment)
