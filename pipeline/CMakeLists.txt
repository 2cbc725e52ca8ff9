# Pipeline parts. Each folder is one library named p3d_<folder>:
#   core         assets, image reading, process set-up (everything links it)
#   tfjs         TensorFlow.js graph models run with libtorch
#   face         face detection, 68 landmarks, 468-point face mesh
#   translation  landmark translation network (photo -> art landmarks)
#   render       CPU rasterisation of a mesh into per-view buffers
#   geometry     face mesh, Laplacian deformation, canonical texture
#   export       glTF binary writer
#   texture      multi-view STROTSS texture optimisation
#   scoring      identity and style descriptors results are scored by
#   reenactment  driving-video tracking, motion as morph targets, the side-by-side clip
#   matting      the person's alpha matte (Robust Video Matting), hair and shoulders included
#   portrait     the whole portrait: the photo warped, the head rendered in, whole-image STROTSS
set(P3D_PIPELINE_PARTS core tfjs face translation render geometry export texture scoring reenactment
    matting portrait
    CACHE INTERNAL "pipeline libraries, lowest layer first")
foreach(part ${P3D_PIPELINE_PARTS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()

# The whole pipeline as one job (job.h), on top of every part.
add_library(p3d_pipeline artifact_writer.cc job.cc likeness_floor.cc result_views.cc)
target_include_directories(p3d_pipeline PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_pipeline PUBLIC p3d_proto
  PRIVATE p3d_core p3d_face p3d_translation p3d_render p3d_geometry p3d_export p3d_texture
          p3d_scoring p3d_reenactment p3d_portrait)

# Evaluation of whole stylizations (p3d_evaluation), on top of the job's pictures.
add_subdirectory(evaluation)
