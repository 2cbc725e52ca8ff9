# The person's alpha matte (hair and shoulders included) with a TF.js graph model.
add_library(p3d_matting person_matte.cc)
target_include_directories(p3d_matting PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(p3d_matting PUBLIC ${OpenCV_LIBS} PRIVATE p3d_tfjs p3d_core p3d_proto torch)
