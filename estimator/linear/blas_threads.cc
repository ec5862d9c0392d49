#include "estimator/linear/blas_threads.h"

#include <mutex>

// OpenBLAS' own entry point, declared weak: null when the process's BLAS is another.
extern "C" void openblas_set_num_threads(int threads) __attribute__((weak));

namespace csslam {

void UseCallerThreadForBlas() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (openblas_set_num_threads != nullptr) openblas_set_num_threads(1);
  });
}

}  // namespace csslam
