csslam_test(factors_test DEPS csslam::factors csslam::datasets)
csslam_test(linear_prior_cost_test DEPS csslam::factors csslam::datasets)
