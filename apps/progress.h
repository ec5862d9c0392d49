#ifndef CSSLAM_APPS_PROGRESS_H_
#define CSSLAM_APPS_PROGRESS_H_

#include <chrono>
#include <string>

namespace csslam {

// The progress of a long run on stderr. On a terminal one line is redrawn at most ten
// times a second: a bar, steps done, elapsed time, rate and ETA. Otherwise (a log file,
// CI) a plain line every few seconds and one at the end, so a redirected log reads
// line by line: "LABEL: step 120/350, 2.1 s, 57 steps/s, ETA 4.0 s". Warnings and errors start on a line of their own (InstallLogSink).
class Progress {
 public:
  // `enabled` false (--progress=false) prints nothing. Without a terminal a line is
  // printed every `plain_period_s` seconds (--progress_period_s; 0: at every update).
  Progress(std::string label, int total, bool enabled, double plain_period_s = 5.0);
  ~Progress() { Finish(); }

  // `done` of `total` steps finished; `detail` is appended ("online  summaries 12").
  void Update(int done, const std::string& detail = "");
  // The last line (once): what was done, in what time.
  void Finish();

  // Ends a redrawn line so that the next text starts on a line of its own.
  static void ClearLine();
  // glog's messages (warnings of the libraries) through ClearLine first: InitTool
  // installs it when stderr is a terminal.
  static void InstallLogSink();

 private:
  std::string Line(int done, const std::string& detail, bool bar) const;

  std::string label_;
  int total_;
  bool enabled_;
  double plain_period_s_;
  bool terminal_;
  bool finished_ = false;
  int done_ = 0;
  std::string detail_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_;
};

}  // namespace csslam

#endif  // CSSLAM_APPS_PROGRESS_H_
