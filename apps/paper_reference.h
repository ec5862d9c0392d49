#ifndef CSSLAM_APPS_PAPER_REFERENCE_H_
#define CSSLAM_APPS_PAPER_REFERENCE_H_

#include <cmath>
#include <string>

namespace csslam {

// The paper's tables: I (M3500, 300 separators, 10 poses/step, 20 ms, 10 ms lag) and
// II (its private visual-inertial headset sequence, 200 separators, 10 keyframes per
// ~0.3 s, 0.1 s lag; the spatial rows failed there: NaN).
enum class PaperTable { kNone, kPoseGraphM3500, kVisualInertial };

struct PaperRow {
  const char* config;
  double translation_m;
  double rotation_rad;
  double server_time_s;
  double message_floats;
};

inline const PaperRow* PaperReference(PaperTable table, const std::string& config) {
  static const PaperRow kTableI[] = {
      {"baseline", 0.407, 0.0343, 0.086, 900},
      {"temporal", 0.357, 0.0311, 0.082, 18725},
      {"spatial", 0.229, 0.0196, 0.082, 5226},
      {"temporal+s", 0.331, 0.0286, 0.089, 1336},
      {"temporal+lc", 0.235, 0.0218, 0.083, 18834},
      {"temporal+s+lc", 0.192, 0.0191, 0.088, 1451},
      {"spatial+s+lc", 0.191, 0.0192, 0.081, 3280},
  };
  static const PaperRow kTableII[] = {
      {"baseline", 0.165, 0.0172, 1.29, 663},
      {"temporal", 0.142, 0.0157, 1.40, 64083},
      {"spatial", NAN, NAN, NAN, NAN},
      {"temporal+s", 0.169, 0.0171, 1.46, 1820},
      {"temporal+lc", 0.129, 0.0139, 1.38, 65220},
      {"temporal+s+lc", 0.129, 0.0140, 1.45, 2237},
      {"spatial+s+lc", NAN, NAN, NAN, NAN},
  };
  if (table == PaperTable::kNone) return nullptr;
  const bool first = table == PaperTable::kPoseGraphM3500;
  const PaperRow* rows = first ? kTableI : kTableII;
  for (int i = 0; i < 7; ++i) {
    if (config == rows[i].config) return &rows[i];
  }
  return nullptr;
}

}  // namespace csslam

#endif  // CSSLAM_APPS_PAPER_REFERENCE_H_
