p3d_add_test(texture_loss_test SOURCES strotss_test.cc texture_lookup_test.cc LIBS p3d_texture)
p3d_add_test(texture_net_test SOURCES feature_net_test.cc keras_features_test.cc LIBS p3d_texture)
p3d_add_test(texture_optimizer_test SOURCES texture_optimizer_test.cc LIBS p3d_texture)
add_executable(texture_bench texture_bench.cc)
target_link_libraries(texture_bench PRIVATE p3d_texture)
add_executable(texture_demo texture_demo.cc)
target_link_libraries(texture_demo PRIVATE p3d_texture p3d_geometry)
# A development tool on top of the geometry stage; built on request only.
set_target_properties(texture_demo PROPERTIES EXCLUDE_FROM_ALL TRUE)
