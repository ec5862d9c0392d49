#ifndef CSSLAM_ESTIMATOR_SCOPED_TIMER_H_
#define CSSLAM_ESTIMATOR_SCOPED_TIMER_H_

#include <chrono>

namespace csslam {

// Adds the wall time of its scope, in seconds, to a counter (a Summary's field, a
// cumulative total): the solvers' and the device's per-part timings.
class ScopedTimer {
 public:
  explicit ScopedTimer(double* seconds)
      : seconds_(seconds), start_(std::chrono::steady_clock::now()) {}
  ~ScopedTimer() {
    *seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  ScopedTimer(const ScopedTimer&) = delete;
  ScopedTimer& operator=(const ScopedTimer&) = delete;

 private:
  double* seconds_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_SCOPED_TIMER_H_
