#ifndef CSSLAM_ESTIMATOR_INITIAL_VALUES_H_
#define CSSLAM_ESTIMATOR_INITIAL_VALUES_H_

#include <functional>
#include <map>

#include "datasets/step_stream.h"
#include "estimator/graph_problem.h"

namespace csslam {

// Initial guesses for a step's new poses, composed from the current estimates of
// known poses along the step's edges (odometry first: an edge from the previous
// pose; else any edge to a known or already-guessed pose). A pose no edge reaches
// keeps the file's value. `lookup` returns the current estimate of a known pose, or
// null when the pose is not known.
std::map<Key, Eigen::VectorXd> InitialGuesses(
    const Step& step, VariableType type,
    const std::function<const Eigen::VectorXd*(Key)>& lookup);

// The same with the current estimates of `known`'s variables.
std::map<Key, Eigen::VectorXd> InitialGuesses(const Step& step, VariableType type,
                                              const GraphProblem& known);

// Adds `step` to `problem`: its new poses at their InitialGuesses, its landmarks, its
// edges. The gauge: when `problem` holds no pose yet, the step's first pose is held
// constant (a landmark cannot fix the rotation). The incremental batch problem every
// per-step solver grows (BatchSolver, the pseudo ground truth).
void AddStep(const Step& step, VariableType type, GraphProblem* problem);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_INITIAL_VALUES_H_
