// The dense factorizations called from several threads at once give, in every call,
// the bits one thread gives alone. The server calls them so (a loop-closure package
// built during a cycle; several sessions' cycles): Debian's single-threaded OpenBLAS
// build has no locks and fails this test (a few calls in a thousand came back wrong,
// bench/RESULTS.md, "Concurrent BLAS calls"); the pthread build that scripts/setup.sh
// installs passes it.
#include <atomic>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "estimator/linear/blas_threads.h"
#include "estimator/linear/dense_cholesky.h"
#include "estimator/symmetric_eigen.h"

// OpenBLAS' own query, weak: null with another BLAS.
extern "C" int openblas_get_num_threads(void) __attribute__((weak));

namespace csslam {
namespace {

TEST(ConcurrentBlasTest, OpenBlasRunsOnTheCallersThread) {
  ASSERT_NE(openblas_get_num_threads, nullptr)
      << "the BLAS linked is not OpenBLAS (scripts/setup.sh installs it)";
  UseCallerThreadForBlas();
  EXPECT_EQ(openblas_get_num_threads(), 1);
}

Eigen::MatrixXd SpdMatrix(int n, unsigned seed) {
  std::srand(seed);
  const Eigen::MatrixXd a = Eigen::MatrixXd::Random(n, n);
  return a.transpose() * a + n * Eigen::MatrixXd::Identity(n, n);
}

TEST(ConcurrentBlasTest, CholeskyFactorsFromFourThreadsEqualOneThreadsBits) {
  // Small blocks, many calls: the race sits in each call's buffer allocation.
  const int n = 64;
  const Eigen::MatrixXd spd = SpdMatrix(n, 3);
  Eigen::MatrixXd reference = spd;
  ASSERT_TRUE(DenseCholesky().Factor(&reference));
  std::atomic<int> wrong{0};
  std::atomic<int> calls{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 10000; ++i) {
        Eigen::MatrixXd factor = spd;
        const bool ok = DenseCholesky().Factor(&factor);
        ++calls;
        if (!ok || factor != reference) ++wrong;
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(calls.load(), 40000);
  EXPECT_EQ(wrong.load(), 0) << "of " << calls.load()
                             << " factorizations from four threads at once";
}

TEST(ConcurrentBlasTest, EigenvaluesFromFourThreadsEqualOneThreadsBits) {
  const int n = 48;
  const Eigen::MatrixXd spd = SpdMatrix(n, 5);
  SymmetricEigen alone;
  ASSERT_TRUE(alone.Compute(spd));
  const Eigen::VectorXd reference = alone.eigenvalues();
  std::atomic<int> wrong{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 2000; ++i) {
        SymmetricEigen eig;
        if (!eig.Compute(spd) || eig.eigenvalues() != reference) ++wrong;
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(wrong.load(), 0) << "of 8000 eigen-decompositions from four threads at once";
}

}  // namespace
}  // namespace csslam
