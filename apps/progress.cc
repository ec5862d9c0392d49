#include "apps/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <mutex>

#include <glog/logging.h>

namespace csslam {
namespace {

std::mutex& StderrMutex() {
  static std::mutex mutex;
  return mutex;
}
bool g_line_open = false;  // a redrawn line is on the terminal (under StderrMutex)

std::string Seconds(double s) {
  char text[32];
  if (s < 60) {
    std::snprintf(text, sizeof(text), "%.1f s", s);
  } else {
    std::snprintf(text, sizeof(text), "%d:%02d min", static_cast<int>(s) / 60,
                  static_cast<int>(s) % 60);
  }
  return text;
}

// glog's messages on a terminal, each on a line of its own after a progress line.
class LineSink : public google::LogSink {
 public:
  void send(google::LogSeverity severity, const char* full_filename,
            const char* base_filename, int line, const google::LogMessageTime& time,
            const char* message, size_t message_len) override {
    (void)full_filename;
    const std::string text = ToString(severity, base_filename, line, time, message, message_len);
    std::lock_guard<std::mutex> lock(StderrMutex());
    if (g_line_open) std::fputs("\n", stderr);
    g_line_open = false;
    std::fprintf(stderr, "%s\n", text.c_str());
  }
};

}  // namespace

Progress::Progress(std::string label, int total, bool enabled, double plain_period_s)
    : label_(std::move(label)),
      total_(total),
      enabled_(enabled),
      plain_period_s_(plain_period_s),
      terminal_(::isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

std::string Progress::Line(int done, const std::string& detail, bool bar) const {
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  std::string line = label_ + ": ";
  if (bar) {
    constexpr int kWidth = 24;
    const int filled = total_ > 0 ? kWidth * done / total_ : 0;
    line += "[" + std::string(filled, '#') + std::string(kWidth - filled, '.') + "] ";
  }
  char text[160];
  std::snprintf(text, sizeof(text), "step %d/%d, %s, %.0f steps/s", done, total_,
                Seconds(elapsed).c_str(), rate);
  line += text;
  if (done < total_ && rate > 0) line += ", ETA " + Seconds((total_ - done) / rate);
  if (!detail.empty()) line += "  " + detail;
  return line;
}

void Progress::Update(int done, const std::string& detail) {
  if (!enabled_ || finished_) return;
  done_ = done;
  detail_ = detail;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_).count();
  if (terminal_) {
    if (since < 0.1 && done < total_) return;
    last_ = now;
    std::lock_guard<std::mutex> lock(StderrMutex());
    std::fprintf(stderr, "\r%s\033[K", Line(done, detail, true).c_str());
    std::fflush(stderr);
    g_line_open = true;
  } else if (since >= plain_period_s_ && done < total_) {
    last_ = now;
    std::lock_guard<std::mutex> lock(StderrMutex());
    std::fprintf(stderr, "%s\n", Line(done, detail, false).c_str());
  }
}

void Progress::Finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  std::lock_guard<std::mutex> lock(StderrMutex());
  if (terminal_) std::fputs("\r", stderr);
  std::fprintf(stderr, "%s%s\n", Line(done_, detail_, terminal_).c_str(),
               terminal_ ? "\033[K" : "");
  g_line_open = false;
}

void Progress::ClearLine() {
  std::lock_guard<std::mutex> lock(StderrMutex());
  if (g_line_open) std::fputs("\n", stderr);
  g_line_open = false;
}

void Progress::InstallLogSink() {
  if (::isatty(STDERR_FILENO) != 1) return;
  static LineSink sink;
  // glog then writes to the sink only: no log files, nothing of its own on stderr.
  FLAGS_logtostderr = false;
  FLAGS_alsologtostderr = false;
  FLAGS_stderrthreshold = google::NUM_SEVERITIES;
  for (int severity = 0; severity < google::NUM_SEVERITIES; ++severity) {
    google::SetLogDestination(severity, "");
  }
  google::AddLogSink(&sink);
}

}  // namespace csslam
