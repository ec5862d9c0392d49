csslam_test(tool_test DEPS csslam_tool)
