#ifndef CSSLAM_APPS_FLAG_CHECKS_H_
#define CSSLAM_APPS_FLAG_CHECKS_H_

#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

namespace csslam {

// The checks of a tool's flags, all made before any work: each failure names the flag
// and the value ("--separator_size must be in [1, 100000], got 0"). Flags are named
// without their dashes. Usage errors (exit 2) and output paths that cannot be written
// (exit 1: an I/O failure, found before the run instead of after it) are kept apart.
//
//   FlagChecks checks;
//   checks.Int("separator_size", FLAGS_separator_size, 1, 100000)
//       .Real("comm_lag_s", FLAGS_comm_lag_s, 0.0, 3600.0)
//       .OutputFile("output_json", FLAGS_output_json);
//   if (!checks.ok()) return checks.Report();
class FlagChecks {
 public:
  // min <= value <= max.
  FlagChecks& Int(const char* flag, std::int64_t value, std::int64_t min, std::int64_t max);
  // A finite number with min <= value <= max (min < value when `above_min`).
  FlagChecks& Real(const char* flag, double value, double min, double max,
                   bool above_min = false);
  FlagChecks& OneOf(const char* flag, const std::string& value,
                    std::initializer_list<const char*> choices);
  // A usage error unless `ok`; `message` names the flag.
  FlagChecks& Require(bool ok, const std::string& message);
  // A comma-separated list of numbers, each checked as Int / Real; `out` gets them.
  FlagChecks& IntList(const char* flag, const std::string& text, std::int64_t min,
                      std::int64_t max, std::vector<std::int64_t>* out);
  FlagChecks& RealList(const char* flag, const std::string& text, double min, double max,
                       std::vector<double>* out);
  // Output paths ("" means none): the file can be created (ProbeOutputFile), the
  // folder exists or is created and takes a file (ProbeOutputDir).
  FlagChecks& OutputFile(const char* flag, const std::string& path);
  FlagChecks& OutputDir(const char* flag, const std::string& path);
  // An input file ("" means none): it exists, is not a folder and can be read.
  FlagChecks& InputFile(const char* flag, const std::string& path);

  bool ok() const { return usage_errors_.empty() && file_errors_.empty(); }
  // Prints every error on stderr; returns 2 if any is a usage error, else 1.
  int Report() const;

 private:
  std::vector<std::string> usage_errors_;
  std::vector<std::string> file_errors_;
};

}  // namespace csslam

#endif  // CSSLAM_APPS_FLAG_CHECKS_H_
