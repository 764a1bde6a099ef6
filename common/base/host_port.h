// Network addresses of the form HOST:PORT ("0.0.0.0:50051", "localhost:0", "[::]:8080"): the
// listen addresses of the coordinator and the worker, and the coordinator address a worker dials.
//
// Thread-safety: pure functions.
#ifndef RTDIFF_COMMON_BASE_HOST_PORT_H_
#define RTDIFF_COMMON_BASE_HOST_PORT_H_

#include <string>

#include "absl/status/statusor.h"

namespace rtdiff {

struct HostPort {
  std::string host;  // as written, brackets kept for IPv6
  int port = 0;      // min_port..65535; 0 = pick a free port (when listening)
};

// INVALID_ARGUMENT naming `field` unless `address` is HOST:PORT with a non-empty host (an IPv6
// host in brackets) and a decimal port in min_port..65535.
[[nodiscard]] absl::StatusOr<HostPort> ParseHostPort(const std::string& address,
                                                     const std::string& field, int min_port = 0);
[[nodiscard]] absl::Status ValidateHostPort(const std::string& address, const std::string& field,
                                            int min_port = 0);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_BASE_HOST_PORT_H_
