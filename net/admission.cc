#include "net/admission.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>
#include <vector>

#include <glog/logging.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>

namespace csslam {
namespace {

std::vector<std::string> Fields(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream in(line);
  std::string field;
  while (in >> field) out.push_back(field);
  return out;
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

}  // namespace

std::string CheckDeviceId(const std::string& id) {
  if (id.empty() || id.size() > 128) return "device_id: must have 1 to 128 characters";
  for (const char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '_' || c == '.';
    if (!ok) return "device_id: only letters, digits, '-', '_' and '.'";
  }
  return "";
}

std::string CheckMapName(const std::string& name) {
  if (name.empty() || name.size() > 128) return "map: must have 1 to 128 characters";
  // A map's name is a folder's under the log and export directories.
  if (name.front() == '.') return "map: must not start with '.'";
  for (const char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '_' || c == '.';
    if (!ok) return "map: only letters, digits, '-', '_' and '.'";
  }
  return "";
}

TokenTable::Digest TokenTable::Sha256(const std::string& text) {
  Digest digest;
  unsigned int size = 0;
  CHECK_EQ(EVP_Digest(text.data(), text.size(), digest.data(), &size, EVP_sha256(), nullptr),
           1)
      << "SHA-256 failed";
  CHECK_EQ(size, digest.size());
  return digest;
}

Status TokenTable::Read(const std::string& path, TokenTable* table) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error("cannot read the tokens file " + path);
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return Status::Error("error reading the tokens file " + path);
  return Parse(text.str(), path, table);
}

Status TokenTable::Parse(const std::string& text, const std::string& name, TokenTable* table) {
  std::map<std::string, Digest> digests;
  std::map<std::string, int> line_of;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = name + ":" + std::to_string(number) + ": ";
    if (!line.empty() && line.back() == '\r') line.pop_back();  // CRLF files
    const std::vector<std::string> fields = Fields(line);
    if (fields.empty() || fields[0][0] == '#') continue;
    if (fields.size() != 2) {
      return Status::Error(where + "expected DEVICE_ID TOKEN, found " +
                           std::to_string(fields.size()) + " field" +
                           (fields.size() == 1 ? "" : "s"));
    }
    const std::string& id = fields[0];
    const std::string& token = fields[1];
    const std::string bad_id = CheckDeviceId(id);
    if (!bad_id.empty()) return Status::Error(where + bad_id);
    const auto seen = line_of.find(id);
    if (seen != line_of.end()) {
      return Status::Error(where + "device " + id + " is listed twice (first on line " +
                           std::to_string(seen->second) + ")");
    }
    // The token itself is never echoed: the message may end up in a shared log.
    if (static_cast<int>(token.size()) < kMinTokenLength) {
      return Status::Error(where + "the token of device " + id + " has " +
                           std::to_string(token.size()) + " characters, at least " +
                           std::to_string(kMinTokenLength) + " are needed");
    }
    for (const char c : token) {
      if (c < 0x21 || c > 0x7e) {
        return Status::Error(where + "the token of device " + id +
                             " has a character that is not printable ASCII");
      }
    }
    line_of[id] = number;
    digests[id] = Sha256(token);
  }
  if (digests.empty()) {
    return Status::Error(name + ": no tokens (expected lines DEVICE_ID TOKEN)");
  }
  table->digests_ = std::move(digests);
  return Status::Ok();
}

bool TokenTable::Check(const std::string& device_id, const std::string& token) const {
  // The digest is computed and compared whether or not the device is listed, so that
  // an unknown device and a wrong token take the same time.
  static const Digest kNoDevice = Sha256("csslam: no such device");
  const Digest presented = Sha256(token);
  const auto it = digests_.find(device_id);
  const Digest& expected = it != digests_.end() ? it->second : kNoDevice;
  const bool same = CRYPTO_memcmp(presented.data(), expected.data(), presented.size()) == 0;
  return same && it != digests_.end();
}

bool IsLoopbackAddress(const std::string& address) {
  std::string host;
  if (!address.empty() && address[0] == '[') {
    const size_t close = address.find(']');
    if (close == std::string::npos) return false;
    host = address.substr(1, close - 1);
  } else {
    const size_t colon = address.rfind(':');
    if (colon == std::string::npos) return false;
    host = address.substr(0, colon);
    // An unbracketed IPv6 host or a scheme ("unix:/path", "ipv4:..."): not taken.
    if (host.find(':') != std::string::npos) return false;
  }
  if (Lower(host) == "localhost") return true;
  in_addr v4;
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  in6_addr v6;
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
    return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
  }
  return false;
}

}  // namespace csslam
