#ifndef CSSLAM_BASE_STATUS_H_
#define CSSLAM_BASE_STATUS_H_

#include <string>
#include <utility>

namespace csslam {

// The result of an operation on untrusted input (a file, a message): ok, or an
// error whose message names what is wrong and where. Programmer errors are CHECKs.
class Status {
 public:
  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(std::string message) {
    Status s;
    s.ok_ = false;
    s.message_ = std::move(message);
    return s;
  }
  bool ok() const { return ok_; }
  const std::string& message() const { return message_; }

 private:
  bool ok_ = true;
  std::string message_;
};

}  // namespace csslam

#endif  // CSSLAM_BASE_STATUS_H_
