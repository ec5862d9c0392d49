#ifndef CSSLAM_APPS_MAP_BENCH_H_
#define CSSLAM_APPS_MAP_BENCH_H_

#include <string>
#include <vector>

#include "apps/flag_checks.h"
#include "offload/experiment.h"

namespace csslam {

// csslam_bench --devices=K: --dataset cut into K devices (SplitGraph), or the files
// of csslam_generate --kind=split read back (--split=PREFIX), each
// configuration run with one shared map (MapServer) and with a session per device
// (Server), each device scored in its own frame against the joint per-step optimum
// (ComputeJointGroundTruth); the table, and with --output_json the runs with their
// `devices` entries (docs/output_contract.md).
// Checks what the multi-device mode takes (configurations with a server,
// no sweeps, plots, trajectories, CSV, ground truth, perf or threaded runtime).
void CheckMapBenchFlags(int devices, const std::vector<std::string>& configs,
                        FlagChecks* checks);
int RunMapBench(int devices, const std::vector<std::string>& configs,
                const ExperimentOptions& options);

}  // namespace csslam

#endif  // CSSLAM_APPS_MAP_BENCH_H_
