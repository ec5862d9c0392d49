#ifndef CSSLAM_TEST_M3500_PREFIX_H_
#define CSSLAM_TEST_M3500_PREFIX_H_

// The bundled M3500's first poses as a step stream with its pseudo ground truth, and
// one configuration run through the simulated runtime on it: the set-up of the tests
// that check end-to-end behaviour on the paper's data.

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/experiment.h"

namespace csslam {

struct M3500Prefix {
  PoseGraph graph;
  std::vector<Step> steps;
  PseudoGroundTruth truth;

  // Loads the first `poses` poses (10 per step) of a bundled graph; false (with a test
  // failure) if it cannot.
  bool Load(int poses, const std::string& file = "manhattan.g2o") {
    PoseGraph full;
    const Status read =
        ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + file, G2oReadOptions(), &full);
    EXPECT_TRUE(read.ok()) << read.message();
    if (!read.ok()) return false;
    graph = full.Prefix(poses);
    steps = MakeSteps(graph, 10);
    const Status truth_status =
        ComputePseudoGroundTruth(graph, PseudoGroundTruthOptions(), &truth);
    EXPECT_TRUE(truth_status.ok()) << truth_status.message();
    return truth_status.ok();
  }

  RunMetrics Run(const std::string& config, const ExperimentOptions& options) const {
    Configuration configuration;
    EXPECT_TRUE(ParseConfiguration(config, &configuration).ok()) << config;
    RunMetrics metrics;
    SimulationResult result;
    EXPECT_TRUE(RunExperiment(graph.pose_type(), steps, truth, configuration, options, {},
                              &metrics, &result)
                    .ok());
    return metrics;
  }
};

}  // namespace csslam

#endif  // CSSLAM_TEST_M3500_PREFIX_H_
