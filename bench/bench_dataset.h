#ifndef CSSLAM_BENCH_BENCH_DATASET_H_
#define CSSLAM_BENCH_BENCH_DATASET_H_

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"

namespace csslam {

// The benchmarks' stream: 10 poses per step, as the paper's setting.
constexpr int kBenchPosesPerStep = 10;

// A bundled dataset read once per benchmark process (outside every timed loop) and cut
// into steps.
struct BenchDataset {
  Status status;
  PoseGraph graph;
  std::vector<Step> steps;
};

inline const BenchDataset& GetBenchDataset(const std::string& file) {
  static std::map<std::string, std::unique_ptr<BenchDataset>> cache;
  std::unique_ptr<BenchDataset>& entry = cache[file];
  if (!entry) {
    entry = std::make_unique<BenchDataset>();
    entry->status = ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + file, G2oReadOptions(),
                            &entry->graph);
    if (entry->status.ok()) entry->steps = MakeSteps(entry->graph, kBenchPosesPerStep);
  }
  return *entry;
}

}  // namespace csslam

#endif  // CSSLAM_BENCH_BENCH_DATASET_H_
