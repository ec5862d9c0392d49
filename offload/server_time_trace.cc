#include "offload/server_time_trace.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "datasets/text_parse.h"

namespace csslam {
namespace {

bool ParseStep(const std::string& text, int* value) {
  char* end = nullptr;
  const long parsed = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || end == nullptr || *end != '\0' || parsed < 0 || parsed > 1 << 30) {
    return false;
  }
  *value = static_cast<int>(parsed);
  return true;
}

}  // namespace

double ServerTimeTrace::CycleTime(int server_step) const {
  if (cycle_s.empty()) return -1.0;
  const auto it = cycle_s.lower_bound(server_step);
  return it != cycle_s.end() ? it->second : cycle_s.rbegin()->second;
}

Status ReadServerTimeTrace(const std::string& path, ServerTimeTrace* trace) {
  *trace = ServerTimeTrace();
  std::ifstream in(path);
  if (!in) return Status::Error("cannot read " + path);
  std::string line;
  int number = 0;
  auto error = [&](const std::string& what) {
    return Status::Error(path + ":" + std::to_string(number) + ": " + what);
  };
  while (std::getline(in, line)) {
    ++number;
    if (number == 1) {
      if (line != "kind,step,seconds") return error("expected the header kind,step,seconds");
      continue;
    }
    if (line.empty()) continue;
    std::stringstream fields(line);
    std::string kind, step_text, seconds_text, extra;
    if (!std::getline(fields, kind, ',') || !std::getline(fields, step_text, ',') ||
        !std::getline(fields, seconds_text, ',') || std::getline(fields, extra, ',')) {
      return error("expected 3 comma-separated fields");
    }
    int step = 0;
    if (!ParseStep(step_text, &step)) return error("step '" + step_text + "' is not a step");
    double seconds = 0.0;
    // 1e6 s (11.6 days) bounds any replayed run: larger is not a time but a bad file.
    if (!ParseReal(seconds_text, &seconds) || !std::isfinite(seconds) || seconds < 0.0 ||
        seconds > 1e6) {
      return error("seconds '" + seconds_text + "' is not a time in [0, 1e6] s");
    }
    if (kind == "cycle") {
      trace->cycle_s[step] = seconds;
    } else if (kind == "package") {
      trace->package_s[step] = seconds;
    } else if (kind == "step") {
      trace->step_s[step] = seconds;
    } else {
      return error("kind '" + kind + "' is not cycle, package or step");
    }
  }
  if (number == 0) return Status::Error(path + ": empty, expected the header kind,step,seconds");
  return Status::Ok();
}

}  // namespace csslam
