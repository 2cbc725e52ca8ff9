# The whole portrait as a picture: the photo warped by the face's deformation, the stylized head
# rendered into it, whole-image STROTSS guided by it (the texture part's image stylizer); the
# bust: the person's matte inflated into depth and merged with the face mesh.
add_library(p3d_portrait photo_warp.cc portrait_bust.cc portrait_stage.cc)
target_include_directories(p3d_portrait PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_portrait
  PUBLIC p3d_proto p3d_geometry p3d_render p3d_texture Eigen3::Eigen ${OpenCV_LIBS}
         nlohmann_json::nlohmann_json
  PRIVATE p3d_core p3d_face p3d_scoring p3d_matting)
