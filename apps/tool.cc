#include "apps/tool.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <vector>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/progress.h"

DECLARE_bool(help);
DECLARE_bool(helpfull);
DECLARE_bool(helpshort);
DECLARE_bool(version);

// gflags ends the process through this pointer on a bad command line (exit 1 by
// default); InitTool points it at an exit with the usage status.
namespace google {
extern void (*gflags_exitfunc)(int);
}  // namespace google

namespace csslam {
namespace {

std::string& Name() {
  static std::string name;
  return name;
}

bool IsOwnFlag(const gflags::CommandLineFlagInfo& flag) {
  return flag.filename.find("apps/") != std::string::npos;
}

bool IsSecretFlag(const std::string& name) { return name == "token"; }

[[noreturn]] void ExitOnBadCommandLine(int code) {
  // gflags has printed what is wrong ("unknown command line flag 'x'").
  if (code != 0) std::cerr << Name() << ": see --help\n";
  std::exit(code == 0 ? kExitSuccess : kExitUsage);
}

[[noreturn]] void ExitAfterHelp(int) { std::exit(kExitSuccess); }

std::string ReadableDefault(const gflags::CommandLineFlagInfo& flag) {
  if (flag.type == "string") return "\"" + flag.default_value + "\"";
  if (flag.type == "double") return ShortestDouble(std::strtod(flag.default_value.c_str(), nullptr));
  return flag.default_value;
}

// "  --name=DEFAULT  description", wrapped at 100 columns.
void PrintOwnFlags() {
  std::vector<gflags::CommandLineFlagInfo> flags;
  gflags::GetAllFlags(&flags);
  std::sort(flags.begin(), flags.end(),
            [](const auto& a, const auto& b) { return a.name < b.name; });
  for (const gflags::CommandLineFlagInfo& flag : flags) {
    if (!IsOwnFlag(flag)) continue;
    std::string line = "  --" + flag.name + "=" + ReadableDefault(flag) + "  ";
    std::istringstream words(flag.description);
    const size_t indent = 6;
    for (std::string word; words >> word;) {
      if (line.size() + word.size() > 99 && line.size() > indent + 10) {
        line.pop_back();  // the space after the last word
        std::cout << line << "\n";
        line = std::string(indent, ' ');
      }
      line += word + " ";
    }
    while (!line.empty() && line.back() == ' ') line.pop_back();
    std::cout << line << "\n";
  }
}

}  // namespace

const std::string& ToolName() { return Name(); }

std::string Printable(const std::string& text) {
  std::string out;
  for (size_t i = 0; i < text.size();) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    // The length of a valid UTF-8 sequence starting here (0: not one).
    size_t n = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
    for (size_t k = 1; k < n; ++k) {
      if (i + k >= text.size() || (static_cast<unsigned char>(text[i + k]) >> 6) != 0x2) n = 0;
    }
    if (n == 1 && (c >= 0x20 || c == '\n' || c == '\t') && c != 0x7f) {
      out += text[i];
    } else if (n > 1) {
      out.append(text, i, n);
    } else {
      char escaped[8];
      std::snprintf(escaped, sizeof(escaped), "\\x%02x", c);
      out += escaped;
      n = 1;
    }
    i += n;
  }
  return out;
}

int Fail(const std::string& message, int code) {
  Progress::ClearLine();
  std::cerr << Name() << ": " << Printable(message) << "\n";
  return code;
}

std::string ShortestDouble(double value) {
  char text[64];
  if (std::floor(value) == value && std::fabs(value) < 1e7) {  // 3600, not 3.6e+03
    std::snprintf(text, sizeof(text), "%.0f", value);
    return text;
  }
  for (int precision = 1; precision <= 17; ++precision) {
    std::snprintf(text, sizeof(text), "%.*g", precision, value);
    if (std::strtod(text, nullptr) == value) break;
  }
  return text;
}

int InitTool(const char* name, const char* usage, int* argc, char*** argv) {
  Name() = name;
  const std::string full_usage =
      std::string(usage) +
      "\n\nExit status: 0 success; 1 runtime failure (bad data, solver failure, a file\n"
      "that cannot be read or written); 2 usage error (unknown flag, malformed or\n"
      "out-of-range value, leftover argument); 3 refused by the server.\n"
      "--helpfull lists gflags' and glog's flags too; --version prints the version.";
  gflags::SetUsageMessage(full_usage);
  gflags::SetVersionString(CSSLAM_VERSION);
  google::gflags_exitfunc = &ExitOnBadCommandLine;
  gflags::ParseCommandLineNonHelpFlags(argc, argv, /*remove_flags=*/true);
  if (FLAGS_version) {
    std::cout << name << " (csslam) " << CSSLAM_VERSION << "\n";
    return kExitSuccess;
  }
  if (FLAGS_help || FLAGS_helpshort) {
    std::cout << name << ": " << full_usage << "\n\nFlags:\n";
    PrintOwnFlags();
    return kExitSuccess;
  }
  if (FLAGS_helpfull) {
    gflags::ShowUsageWithFlagsRestrict((*argv)[0], "");
    return kExitSuccess;
  }
  google::gflags_exitfunc = &ExitAfterHelp;  // --helpon, --helpmatch, --helpxml
  gflags::HandleCommandLineHelpFlags();
  google::gflags_exitfunc = &ExitOnBadCommandLine;
  google::InitGoogleLogging((*argv)[0]);
  FLAGS_logtostderr = true;
  Progress::InstallLogSink();
  if (*argc > 1) {
    return Fail(std::string("unexpected argument '") + (*argv)[1] +
                    "' (every input is a flag, e.g. --dataset=FILE; see --help)",
                kExitUsage);
  }
  return -1;
}

nlohmann::ordered_json FlagSettingsJson() {
  nlohmann::ordered_json settings = nlohmann::ordered_json::object();
  std::vector<gflags::CommandLineFlagInfo> flags;
  gflags::GetAllFlags(&flags);
  for (const gflags::CommandLineFlagInfo& flag : flags) {
    if (!IsOwnFlag(flag)) continue;
    const std::string& v = flag.current_value;
    if (IsSecretFlag(flag.name)) {
      settings[flag.name] = v.empty() ? "" : "(given)";
    } else if (flag.type == "bool") {
      settings[flag.name] = v == "true";
    } else if (flag.type == "int32" || flag.type == "int64") {
      settings[flag.name] = std::stoll(v);
    } else if (flag.type == "uint32" || flag.type == "uint64") {
      settings[flag.name] = std::stoull(v);
    } else if (flag.type == "double") {
      settings[flag.name] = std::strtod(v.c_str(), nullptr);
    } else {
      settings[flag.name] = v;
    }
  }
  return settings;
}

}  // namespace csslam
