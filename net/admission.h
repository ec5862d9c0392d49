#ifndef CSSLAM_NET_ADMISSION_H_
#define CSSLAM_NET_ADMISSION_H_

#include <array>
#include <map>
#include <string>

#include "base/status.h"

namespace csslam {

// Who may open a session on csslam_server (README, "Admission"): a per-device token,
// read from `--tokens_file`. The token binds the device id: a device that presents a
// valid token of another device is refused, so no device reaches another's session.
// Only a SHA-256 digest of each token is kept, and a check compares digests in
// constant time (no exit at the first differing byte), so neither the memory of the
// server nor the time of its answer gives a token away.
class TokenTable {
 public:
  static constexpr int kMinTokenLength = 16;

  // Reads `path`: one `DEVICE_ID TOKEN` a line, separated by spaces or tabs; blank
  // lines and lines starting with '#' are skipped. Refused, naming path:line: a
  // missing or extra field, a device id the service would refuse (CheckDeviceId), a
  // device listed twice, a token shorter than kMinTokenLength or with characters other
  // than printable ASCII; and a file with no entry at all.
  static Status Read(const std::string& path, TokenTable* table);
  // The same on text already read; `name` stands for the file in messages.
  static Status Parse(const std::string& text, const std::string& name, TokenTable* table);

  // True iff `device_id` is listed and `token` is its token.
  bool Check(const std::string& device_id, const std::string& token) const;
  int size() const { return static_cast<int>(digests_.size()); }

 private:
  using Digest = std::array<unsigned char, 32>;
  static Digest Sha256(const std::string& text);
  std::map<std::string, Digest> digests_;
};

// "" or why `id` is not a device id the service accepts: 1 to 128 characters, each a
// letter, a digit, '-', '_' or '.' (an id is a session's name in logs and file names).
std::string CheckDeviceId(const std::string& id);
// "" when `name` is a valid shared map name (the same rule as a device id: 1 to 128
// letters, digits, '-', '_', '.', not starting with '.': it names a folder), else why
// not, naming the field "map".
std::string CheckMapName(const std::string& name);

// Whether a gRPC address HOST:PORT names a loopback interface only: 127.0.0.0/8,
// [::1] (or ::1), an IPv4-mapped 127.x, or "localhost". No name is resolved: any other
// host name, a wildcard (0.0.0.0, [::]) or a unix socket is not loopback.
bool IsLoopbackAddress(const std::string& address);

}  // namespace csslam

#endif  // CSSLAM_NET_ADMISSION_H_
