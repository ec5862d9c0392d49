#ifndef CSSLAM_ESTIMATOR_LINEAR_BLAS_THREADS_H_
#define CSSLAM_ESTIMATOR_LINEAR_BLAS_THREADS_H_

namespace csslam {

// Runs every later BLAS and LAPACK call on its caller's thread: sets OpenBLAS to one
// thread (openblas_set_num_threads(1)) the first time it is called in a process; a
// no-op with another BLAS. Called by the linear layer and the Ceres solves before they
// factor, so every csslam process runs its dense algebra single-threaded whatever the
// OpenBLAS build's default (the machine's core count).
//
// Why one thread, and why the pthread build (scripts/setup.sh): the server calls BLAS
// from several threads at once (the front end's loop-closure packages during a cycle,
// several sessions' cycles), and Debian's single-threaded OpenBLAS build has no locks:
// concurrent calls there corrupt each other's results (bench/RESULTS.md, "Concurrent
// BLAS calls"). The pthread build locks its buffers; one thread keeps the per-call cost
// and the benchmarks' CPU figures as they were.
void UseCallerThreadForBlas();

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_BLAS_THREADS_H_
