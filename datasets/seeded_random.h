#ifndef CSSLAM_DATASETS_SEEDED_RANDOM_H_
#define CSSLAM_DATASETS_SEEDED_RANDOM_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace csslam {

// SplitMix64 step: turns one user seed into well-separated seeds for independent
// streams, so that e.g. a generator's trajectory does not change with its noise levels.
inline std::uint64_t SplitMix64(std::uint64_t* state) {
  std::uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// Random draws of the synthetic generators, built only on std::mt19937_64's raw
// output, whose sequence the standard fixes; std::*_distribution are
// implementation-defined and would make the generated files differ between standard
// libraries (given the same libm).
class SeededRandom {
 public:
  explicit SeededRandom(std::uint64_t seed) : engine_(seed) {}

  // Uniform in the open interval (0, 1): never 0, so that log() below is finite.
  double Uniform() { return (static_cast<double>(engine_() >> 11) + 0.5) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  bool Bernoulli(double p) { return Uniform() < p; }
  bool Coin() { return (engine_() >> 63) != 0; }
  // Uniform in [0, n).
  int Index(int n) {
    return std::min(n - 1, static_cast<int>(Uniform() * static_cast<double>(n)));
  }

  // N(0, 1) by Box-Muller; both values of a pair are used.
  double Gaussian() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double radius = std::sqrt(-2.0 * std::log(Uniform()));
    const double angle = 2.0 * M_PI * Uniform();
    spare_ = radius * std::sin(angle);
    has_spare_ = true;
    return radius * std::cos(angle);
  }
  Eigen::Vector3d Gaussian3() {
    Eigen::Vector3d g;
    for (int k = 0; k < 3; ++k) g[k] = Gaussian();
    return g;
  }
  // Fisher-Yates.
  template <typename T>
  void Shuffle(std::vector<T>* items) {
    for (int i = static_cast<int>(items->size()) - 1; i > 0; --i) {
      std::swap((*items)[i], (*items)[Index(i + 1)]);
    }
  }

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace csslam

#endif  // CSSLAM_DATASETS_SEEDED_RANDOM_H_
