#ifndef CSSLAM_APPS_PAPER_REFERENCE_H_
#define CSSLAM_APPS_PAPER_REFERENCE_H_

#include <string>

namespace csslam {

// The paper's Table I (M3500, 300 separators, 10 poses/step, 20 ms, 10 ms lag).
struct PaperRow {
  const char* config;
  double translation_m;
  double rotation_rad;
  double server_time_s;
  double message_floats;
};

inline const PaperRow* PaperReference(const std::string& config) {
  static const PaperRow kRows[] = {
      {"baseline", 0.407, 0.0343, 0.086, 900},
      {"temporal", 0.357, 0.0311, 0.082, 18725},
      {"spatial", 0.229, 0.0196, 0.082, 5226},
      {"temporal+s", 0.331, 0.0286, 0.089, 1336},
      {"temporal+lc", 0.235, 0.0218, 0.083, 18834},
      {"temporal+s+lc", 0.192, 0.0191, 0.088, 1451},
      {"spatial+s+lc", 0.191, 0.0192, 0.081, 3280},
  };
  for (const PaperRow& row : kRows) {
    if (config == row.config) return &row;
  }
  return nullptr;
}

}  // namespace csslam

#endif  // CSSLAM_APPS_PAPER_REFERENCE_H_
