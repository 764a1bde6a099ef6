#include "common/rpc/transport.h"

#include <arpa/inet.h>
#include <grpcpp/security/auth_context.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/security/tls_certificate_provider.h>
#include <grpcpp/security/tls_credentials_options.h>

#include <cstring>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/base/durable_file.h"
#include "common/base/host_port.h"

namespace rtdiff {
namespace {

// The file must exist and hold a PEM block whose label contains `kind` ("CERTIFICATE",
// "PRIVATE KEY").
absl::Status CheckPemFile(const std::string& path, absl::string_view flag, absl::string_view kind) {
  absl::StatusOr<std::string> bytes = ReadFileBytes(path);
  if (!bytes.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(flag, " ", path, ": ", bytes.status().message()));
  }
  const size_t begin = bytes->find("-----BEGIN ");
  const size_t end_of_label = begin == std::string::npos ? begin : bytes->find("-----", begin + 11);
  if (end_of_label == std::string::npos ||
      !absl::StrContains(absl::string_view(*bytes).substr(begin, end_of_label - begin), kind)) {
    return absl::InvalidArgumentError(absl::StrCat(flag, " ", path, ": holds no PEM ", kind,
                                                   " block (-----BEGIN ...", kind, "-----)"));
  }
  return absl::OkStatus();
}

std::shared_ptr<grpc::experimental::FileWatcherCertificateProvider> Provider(
    const TransportOptions& options) {
  return std::make_shared<grpc::experimental::FileWatcherCertificateProvider>(
      options.tls_key, options.tls_cert, options.tls_ca,
      static_cast<unsigned int>(options.refresh_seconds));
}

}  // namespace

bool IsLoopbackHost(absl::string_view host) {
  if (host == "localhost") return true;
  if (absl::ConsumePrefix(&host, "[")) {
    if (!absl::ConsumeSuffix(&host, "]")) return false;
  }
  const std::string h(host);
  in_addr v4{};
  if (::inet_pton(AF_INET, h.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (::inet_pton(AF_INET6, h.c_str(), &v6) == 1) {
    static const in6_addr loopback = IN6ADDR_LOOPBACK_INIT;
    return std::memcmp(&v6, &loopback, sizeof(v6)) == 0;
  }
  return false;
}

absl::Status ValidateTransport(const TransportOptions& options, const std::string& address,
                               absl::string_view address_flag) {
  absl::StatusOr<HostPort> hp = ParseHostPort(address, std::string(address_flag));
  if (!hp.ok()) return hp.status();
  if (options.tls()) {
    const std::vector<std::pair<const char*, const std::string*>> files = {
        {"--tls-cert", &options.tls_cert},
        {"--tls-key", &options.tls_key},
        {"--tls-ca", &options.tls_ca}};
    for (const auto& [flag, value] : files) {
      if (value->empty()) {
        return absl::InvalidArgumentError(absl::StrCat(
            flag, " is missing: TLS needs all three of --tls-cert, --tls-key and --tls-ca"));
      }
    }
    if (options.insecure) {
      return absl::InvalidArgumentError("--insecure cannot be combined with --tls-* files");
    }
    if (options.refresh_seconds < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("--tls-refresh-seconds must be >= 1, got ", options.refresh_seconds));
    }
    if (absl::Status s = CheckPemFile(options.tls_cert, "--tls-cert", "CERTIFICATE"); !s.ok()) {
      return s;
    }
    if (absl::Status s = CheckPemFile(options.tls_key, "--tls-key", "PRIVATE KEY"); !s.ok()) {
      return s;
    }
    return CheckPemFile(options.tls_ca, "--tls-ca", "CERTIFICATE");
  }
  if (!options.insecure && !IsLoopbackHost(hp->host)) {
    return absl::FailedPreconditionError(absl::StrCat(
        address_flag, " ", address,
        " is not a loopback address and no TLS is configured: give --tls-cert, --tls-key and "
        "--tls-ca, or --insecure to use plaintext anyway"));
  }
  return absl::OkStatus();
}

std::shared_ptr<grpc::ServerCredentials> MakeServerCredentials(const TransportOptions& options) {
  if (!options.tls()) return grpc::InsecureServerCredentials();
  grpc::experimental::TlsServerCredentialsOptions tls(Provider(options));
  tls.watch_identity_key_cert_pairs();
  tls.watch_root_certs();
  tls.set_cert_request_type(GRPC_SSL_REQUEST_CLIENT_CERTIFICATE_AND_VERIFY);
  return grpc::experimental::TlsServerCredentials(tls);
}

std::shared_ptr<grpc::ChannelCredentials> MakeChannelCredentials(const TransportOptions& options) {
  if (!options.tls()) return grpc::InsecureChannelCredentials();
  grpc::experimental::TlsChannelCredentialsOptions tls;
  tls.set_certificate_provider(Provider(options));
  tls.watch_identity_key_cert_pairs();
  tls.watch_root_certs();
  return grpc::experimental::TlsCredentials(tls);
}

std::string PeerSpiffeId(const grpc::AuthContext& context) {
  if (!context.IsPeerAuthenticated()) return "";
  const std::vector<grpc::string_ref> ids =
      context.FindPropertyValues(GRPC_PEER_SPIFFE_ID_PROPERTY_NAME);
  if (ids.size() != 1) return "";
  return std::string(ids.front().data(), ids.front().size());
}

bool IsWorkerIdentity(absl::string_view spiffe_id, absl::string_view worker_path_prefix) {
  if (!absl::ConsumePrefix(&spiffe_id, "spiffe://")) return false;
  const size_t slash = spiffe_id.find('/');
  if (slash == 0 || slash == absl::string_view::npos) return false;  // no trust domain or path
  return absl::StartsWith(spiffe_id.substr(slash), worker_path_prefix);
}

}  // namespace rtdiff
