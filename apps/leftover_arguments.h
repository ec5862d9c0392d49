#ifndef CSSLAM_APPS_LEFTOVER_ARGUMENTS_H_
#define CSSLAM_APPS_LEFTOVER_ARGUMENTS_H_

#include <iostream>
#include <string>

namespace csslam {

// After gflags has removed the flags: a leftover argument (`csslam_run small.g2o`) is a
// usage error (exit 2), not silently ignored. Returns 0 when there is none.
inline int RefuseLeftoverArguments(const std::string& tool, int argc, char** argv) {
  if (argc <= 1) return 0;
  std::cerr << tool << ": unexpected argument '" << argv[1]
            << "' (every input is a flag, e.g. --dataset=FILE; see --help)\n";
  return 2;
}

}  // namespace csslam

#endif  // CSSLAM_APPS_LEFTOVER_ARGUMENTS_H_
