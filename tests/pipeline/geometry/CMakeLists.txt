p3d_add_test(geometry_test
  SOURCES face_topology_test.cc laplacian_deformer_test.cc canonical_texture_test.cc
          rim_fill_test.cc turn_search_test.cc unseen_side_test.cc
  LIBS p3d_geometry_core p3d_core)

# The whole stage on real photos (face models, translation network): skipped without them.
p3d_add_test(geometry_stage_test SOURCES geometry_stage_test.cc head_frame_test.cc LIBS p3d_geometry p3d_evaluation p3d_render p3d_core)
