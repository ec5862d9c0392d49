csslam_library(datasets
  SOURCES pose_graph.cc pose_ops.cc text_parse.cc g2o_io.cc initial_guess.cc step_stream.cc synthetic.cc tum_io.cc
    multi_device.cc
    value_bounds.cc
  PUBLIC_DEPS Eigen3::Eigen csslam::factors glog::glog)
target_sources(csslam_datasets PRIVATE vio_generator.cc)
