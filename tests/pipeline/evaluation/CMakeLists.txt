# Top-1 choice logic, pair selection and the pose measures.
p3d_add_test(evaluation_test SOURCES retrieval_test.cc pose_evaluation_test.cc LIBS p3d_evaluation p3d_render p3d_core)
