csslam_test(factors_test DEPS csslam::factors csslam::datasets)
