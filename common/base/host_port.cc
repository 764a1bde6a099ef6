#include "common/base/host_port.h"

#include <cctype>

#include "absl/strings/str_cat.h"

namespace rtdiff {

absl::StatusOr<HostPort> ParseHostPort(const std::string& address, const std::string& field,
                                       int min_port) {
  const auto bad = [&] {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " must be HOST:PORT with a port in ", min_port,
                     "..65535 (e.g. 127.0.0.1:50051), got '", address, "'"));
  };
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == address.size()) return bad();
  HostPort out;
  out.host = address.substr(0, colon);
  const std::string port = address.substr(colon + 1);
  if (port.size() > 5) return bad();
  for (char c : port) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return bad();
  }
  out.port = std::stoi(port);
  if (out.port < min_port || out.port > 65535) return bad();
  const bool bracketed = out.host.front() == '[';
  if (bracketed != (out.host.back() == ']') || (bracketed && out.host.size() < 3)) return bad();
  if (!bracketed && out.host.find(':') != std::string::npos) return bad();  // IPv6 needs [ ]
  return out;
}

absl::Status ValidateHostPort(const std::string& address, const std::string& field, int min_port) {
  return ParseHostPort(address, field, min_port).status();
}

}  // namespace rtdiff
