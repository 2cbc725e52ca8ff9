# Reenactment from a driving video (paper Section 6.1): face tracking, motion of the stylized
# head as morph targets, and the side-by-side clip.
add_library(p3d_reenactment driving_track.cc motion.cc mouth_interior.cc reenactment_clip.cc)
target_include_directories(p3d_reenactment PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_reenactment
  PUBLIC p3d_core p3d_face p3d_export p3d_render nlohmann_json::nlohmann_json
  PRIVATE p3d_geometry_core ${OpenCV_LIBS})
