csslam_app(csslam_batch SOURCES csslam_batch.cc DEPS csslam::estimator)
csslam_app(csslam_generate SOURCES csslam_generate.cc DEPS csslam::datasets)
