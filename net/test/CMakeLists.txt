# Added from test/CMakeLists.txt, after enable_testing().
csslam_test(net_codec_test DEPS csslam::net_protocol)
