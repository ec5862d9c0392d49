#include "net/host_port.h"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstring>

namespace csslam {

Status ParseHostPort(const std::string& address, int min_port, std::string* host, int* port) {
  const std::string quoted = "'" + address.substr(0, 80) + "'";
  std::string port_text;
  if (!address.empty() && address[0] == '[') {
    const std::size_t close = address.find(']');
    if (close == std::string::npos || close + 1 >= address.size() || address[close + 1] != ':') {
      return Status::Error(quoted + " is not [IPV6]:PORT");
    }
    *host = address.substr(1, close - 1);
    port_text = address.substr(close + 2);
  } else {
    const std::size_t colon = address.rfind(':');
    if (colon == std::string::npos) {
      return Status::Error(quoted + " has no port: expected HOST:PORT");
    }
    *host = address.substr(0, colon);
    port_text = address.substr(colon + 1);
    if (host->find(':') != std::string::npos) {
      return Status::Error(quoted + " is not HOST:PORT (an IPv6 host goes in brackets: "
                           "[::1]:PORT)");
    }
  }
  if (host->empty()) return Status::Error(quoted + " has no host: expected HOST:PORT");
  for (const char c : *host) {
    if (std::isspace(static_cast<unsigned char>(c)) || c == '/') {
      return Status::Error(quoted + ": '" + host->substr(0, 80) + "' is not a host");
    }
  }
  const std::string range = "[" + std::to_string(min_port) + ", 65535]";
  if (port_text.empty() || port_text.size() > 5 ||
      port_text.find_first_not_of("0123456789") != std::string::npos) {
    return Status::Error(quoted + ": port '" + port_text.substr(0, 80) +
                         "' is not a number in " + range);
  }
  *port = std::stoi(port_text);
  if (*port < min_port || *port > 65535) {
    return Status::Error(quoted + ": port " + port_text + " is outside " + range);
  }
  return Status::Ok();
}

std::string JoinHostPort(const std::string& host, int port) {
  const bool bracketed = host.size() >= 2 && host.front() == '[' && host.back() == ']';
  const bool v6 = !bracketed && host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

std::string BindProblem(const std::string& host, int port) {
  addrinfo hints = {};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int code = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &found); code != 0) {
    return std::string("cannot resolve the host: ") + ::gai_strerror(code);
  }
  std::string problem;
  for (addrinfo* a = found; a != nullptr; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    const int one = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));  // as gRPC does
    if (::bind(fd, a->ai_addr, a->ai_addrlen) != 0 && problem.empty()) {
      problem = std::strerror(errno);
    }
    ::close(fd);
  }
  ::freeaddrinfo(found);
  return problem;
}

std::string TcpConnectProblem(const std::string& host, int port, double timeout_s) {
  addrinfo hints = {};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int code = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &found); code != 0) {
    return std::string("cannot resolve the host: ") + ::gai_strerror(code);
  }
  std::string problem = "no address";
  for (addrinfo* a = found; a != nullptr && !problem.empty(); a = a->ai_next) {
    const int fd =
        ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) continue;
    if (::connect(fd, a->ai_addr, a->ai_addrlen) == 0) {
      problem.clear();
    } else if (errno == EINPROGRESS) {
      pollfd p = {fd, POLLOUT, 0};
      const int ready = ::poll(&p, 1, static_cast<int>(timeout_s * 1000.0));
      int error = 0;
      socklen_t length = sizeof(error);
      if (ready == 1 && ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &error, &length) == 0 &&
          error == 0) {
        problem.clear();
      } else {
        problem = ready == 0 ? "timed out" : std::strerror(error != 0 ? error : errno);
      }
    } else {
      problem = std::strerror(errno);
    }
    ::close(fd);
  }
  ::freeaddrinfo(found);
  return problem;
}

}  // namespace csslam
