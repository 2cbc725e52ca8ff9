p3d_add_test(p3d_proto_test SANITIZE SOURCES job_params_test.cc job_resource_test.cc LIBS p3d_proto)
