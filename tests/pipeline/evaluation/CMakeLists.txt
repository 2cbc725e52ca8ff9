# Top-1 choice logic and pair selection.
p3d_add_test(evaluation_test SOURCES retrieval_test.cc LIBS p3d_evaluation)
