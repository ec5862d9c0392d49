#ifndef CSSLAM_NET_HOST_PORT_H_
#define CSSLAM_NET_HOST_PORT_H_

#include <string>

#include "base/status.h"

namespace csslam {

// A network address as the tools take it: HOST:PORT or [IPV6]:PORT, HOST non-empty
// (a name or a literal; nothing is resolved), PORT decimal digits in [min_port, 65535].
// The error quotes the address and says which part is wrong, for the caller to prefix
// with its flag.
Status ParseHostPort(const std::string& address, int min_port, std::string* host, int* port);

// The address of `host` and `port` as ParseHostPort reads it: HOST:PORT, or [HOST]:PORT
// when the host is an IPv6 literal (it holds a ':'; one already in brackets is kept).
std::string JoinHostPort(const std::string& host, int port);

// Why `host`:`port` cannot be bound by a TCP listener now (strerror, e.g. "Address
// already in use"), or "" when it can. For the message after a listener failed.
std::string BindProblem(const std::string& host, int port);

// Why a TCP connection to `host`:`port` cannot be opened within `timeout_s` ("" when it
// can; it is closed at once). Tells an unreachable server from one that answers.
std::string TcpConnectProblem(const std::string& host, int port, double timeout_s);

}  // namespace csslam

#endif  // CSSLAM_NET_HOST_PORT_H_
