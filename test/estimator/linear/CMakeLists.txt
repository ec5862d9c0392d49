csslam_test(dense_cholesky_test DEPS csslam::estimator)
csslam_test(sparse_cholesky_test DEPS csslam::estimator)
csslam_test(block_cholesky_test DEPS csslam::estimator)
csslam_test(normal_equations_test DEPS csslam::estimator)
