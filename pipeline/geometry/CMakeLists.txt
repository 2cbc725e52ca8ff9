# Face mesh from the 468 face-mesh points, Laplacian deformation, canonical texture
# (p3d_geometry_core, no model files beyond the face-mesh layout), and the geometry stage on
# top of face detection and landmark translation (p3d_geometry).
add_library(p3d_geometry_core
  canonical_texture.cc
  face_deformation.cc
  face_topology.cc
  laplacian_deformer.cc
  rim_fill.cc
  turn_search.cc
  unseen_side.cc
)
target_include_directories(p3d_geometry_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_geometry_core
  PUBLIC p3d_render p3d_proto Eigen3::Eigen ${OpenCV_LIBS}
  PRIVATE p3d_core nlohmann_json::nlohmann_json)

add_library(p3d_geometry geometry_stage.cc head_frame.cc pose_refinement.cc)
target_link_libraries(p3d_geometry
  PUBLIC p3d_geometry_core p3d_face nlohmann_json::nlohmann_json
  PRIVATE p3d_translation)
