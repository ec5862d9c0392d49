#include "apps/output_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace csslam {
namespace {

std::string Reason() { return std::strerror(errno); }

// Writes all of `contents` to `fd` and closes it; "" or what failed.
std::string WriteAndClose(int fd, const std::string& contents) {
  const char* data = contents.data();
  size_t left = contents.size();
  std::string error;
  while (left > 0) {
    const ssize_t n = ::write(fd, data, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      error = n < 0 ? Reason() : "nothing written";
      break;
    }
    data += n;
    left -= static_cast<size_t>(n);
  }
  if (::close(fd) != 0 && error.empty()) error = Reason();
  return error;
}

std::string Folder(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? "." : parent.string();
}

// A file can be made in `dir` (made and removed again).
Status ProbeFolder(const std::string& dir, const std::string& what) {
  const std::string probe = (std::filesystem::path(dir) /
                             (".csslam_probe." + std::to_string(::getpid())))
                                .string();
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  if (fd < 0) return Status::Error("cannot write " + what + ": " + Reason());
  ::close(fd);
  ::unlink(probe.c_str());
  return Status::Ok();
}

}  // namespace

Status WriteOutputFile(const std::string& path, const std::string& contents) {
  struct stat info;
  if (::stat(path.c_str(), &info) == 0 && !S_ISREG(info.st_mode)) {
    if (S_ISDIR(info.st_mode)) return Status::Error("cannot write " + path + ": a folder");
    const int fd = ::open(path.c_str(), O_WRONLY | O_TRUNC);
    if (fd < 0) return Status::Error("cannot write " + path + ": " + Reason());
    const std::string error = WriteAndClose(fd, contents);
    if (!error.empty()) return Status::Error("cannot write " + path + ": " + error);
    return Status::Ok();
  }
  const std::string temporary = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0666);
  if (fd < 0) return Status::Error("cannot write " + path + ": " + Reason());
  std::string error = WriteAndClose(fd, contents);
  if (error.empty() && std::rename(temporary.c_str(), path.c_str()) != 0) error = Reason();
  if (!error.empty()) {
    ::unlink(temporary.c_str());
    return Status::Error("cannot write " + path + ": " + error);
  }
  return Status::Ok();
}

Status WriteJsonFile(const std::string& path, const nlohmann::ordered_json& json) {
  return WriteOutputFile(path, json.dump(1, ' ', /*ensure_ascii=*/false,
                                         nlohmann::ordered_json::error_handler_t::replace) +
                                   "\n");
}

Status ProbeOutputFile(const std::string& path) {
  struct stat info;
  if (::stat(path.c_str(), &info) == 0) {
    if (S_ISDIR(info.st_mode)) return Status::Error("cannot write " + path + ": a folder");
    if (!S_ISREG(info.st_mode)) {
      const int fd = ::open(path.c_str(), O_WRONLY | O_NONBLOCK);
      if (fd < 0) return Status::Error("cannot write " + path + ": " + Reason());
      ::close(fd);
      return Status::Ok();
    }
  }
  const std::string folder = Folder(path);
  if (::stat(folder.c_str(), &info) != 0 || !S_ISDIR(info.st_mode)) {
    return Status::Error("cannot write " + path + ": no folder " + folder);
  }
  return ProbeFolder(folder, path);
}

Status ProbeOutputDir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error("cannot create the folder " + dir + ": " + ec.message());
  if (!std::filesystem::is_directory(dir, ec)) {
    return Status::Error("cannot write into " + dir + ": not a folder");
  }
  return ProbeFolder(dir, "into " + dir);
}

}  // namespace csslam
