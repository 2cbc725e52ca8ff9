p3d_add_test(render_test SOURCES mesh_test.cc rasterizer_test.cc LIBS p3d_render)
