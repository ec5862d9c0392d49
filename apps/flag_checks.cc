#include "apps/flag_checks.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <sys/stat.h>

#include "apps/output_file.h"
#include "apps/tool.h"

namespace csslam {
namespace {

std::string Dashed(const char* flag) { return std::string("--") + flag; }

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  for (std::string part; std::getline(in, part, ',');) parts.push_back(part);
  return parts;
}

}  // namespace

FlagChecks& FlagChecks::Int(const char* flag, std::int64_t value, std::int64_t min,
                            std::int64_t max) {
  if (value < min || value > max) {
    usage_errors_.push_back(Dashed(flag) + " must be in [" + std::to_string(min) + ", " +
                            std::to_string(max) + "], got " + std::to_string(value));
  }
  return *this;
}

FlagChecks& FlagChecks::Real(const char* flag, double value, double min, double max,
                             bool above_min) {
  const bool low = above_min ? !(value > min) : !(value >= min);
  if (!std::isfinite(value) || low || !(value <= max)) {
    usage_errors_.push_back(Dashed(flag) + " must be a finite number in " +
                            (above_min ? "(" : "[") + ShortestDouble(min) + ", " +
                            ShortestDouble(max) + "], got " + ShortestDouble(value));
  }
  return *this;
}

FlagChecks& FlagChecks::OneOf(const char* flag, const std::string& value,
                              std::initializer_list<const char*> choices) {
  std::string list;
  for (const char* choice : choices) {
    if (value == choice) return *this;
    list += (list.empty() ? "" : ", ") + std::string(choice);
  }
  usage_errors_.push_back(Dashed(flag) + " must be one of " + list + ", got '" + value + "'");
  return *this;
}

FlagChecks& FlagChecks::Require(bool ok, const std::string& message) {
  if (!ok) usage_errors_.push_back(message);
  return *this;
}

FlagChecks& FlagChecks::IntList(const char* flag, const std::string& text, std::int64_t min,
                                std::int64_t max, std::vector<std::int64_t>* out) {
  out->clear();
  if (text.empty()) return *this;
  for (const std::string& part : SplitCommas(text)) {
    char* end = nullptr;
    errno = 0;
    const long long value = std::strtoll(part.c_str(), &end, 10);
    if (part.empty() || *end != '\0' || errno == ERANGE || value < min || value > max) {
      usage_errors_.push_back(Dashed(flag) + ": '" + part + "' is not an integer in [" +
                              std::to_string(min) + ", " + std::to_string(max) + "]");
      return *this;
    }
    out->push_back(value);
  }
  return *this;
}

FlagChecks& FlagChecks::RealList(const char* flag, const std::string& text, double min,
                                 double max, std::vector<double>* out) {
  out->clear();
  if (text.empty()) return *this;
  for (const std::string& part : SplitCommas(text)) {
    char* end = nullptr;
    const double value = std::strtod(part.c_str(), &end);
    if (part.empty() || *end != '\0' || !std::isfinite(value) || value < min || value > max) {
      usage_errors_.push_back(Dashed(flag) + ": '" + part + "' is not a number in [" +
                              ShortestDouble(min) + ", " + ShortestDouble(max) + "]");
      return *this;
    }
    out->push_back(value);
  }
  return *this;
}

FlagChecks& FlagChecks::OutputFile(const char* flag, const std::string& path) {
  if (path.empty()) return *this;
  const Status status = ProbeOutputFile(path);
  if (!status.ok()) file_errors_.push_back(Dashed(flag) + ": " + status.message());
  return *this;
}

FlagChecks& FlagChecks::OutputDir(const char* flag, const std::string& path) {
  if (path.empty()) return *this;
  const Status status = ProbeOutputDir(path);
  if (!status.ok()) file_errors_.push_back(Dashed(flag) + ": " + status.message());
  return *this;
}

FlagChecks& FlagChecks::InputFile(const char* flag, const std::string& path) {
  if (path.empty()) return *this;
  struct stat info;
  if (::stat(path.c_str(), &info) != 0) {
    file_errors_.push_back(Dashed(flag) + ": cannot read " + path + ": " +
                           std::strerror(errno));
  } else if (S_ISDIR(info.st_mode)) {
    file_errors_.push_back(Dashed(flag) + ": " + path + " is a folder, not a file");
  } else if (!std::ifstream(path)) {
    file_errors_.push_back(Dashed(flag) + ": cannot read " + path);
  }
  return *this;
}

int FlagChecks::Report() const {
  for (const std::string& e : usage_errors_) Fail(e, kExitUsage);
  for (const std::string& e : file_errors_) Fail(e, kExitFailure);
  return usage_errors_.empty() ? kExitFailure : kExitUsage;
}

}  // namespace csslam
