// AccessPolicy: who may call which coordinator service (docs/security.md).
//
// With TLS (identities required), a worker is a peer whose verified certificate carries a SPIFFE
// ID with a path starting `worker_path_prefix` (spiffe://rtdiff/worker/w1): only such peers may
// call WorkerGateway, and their worker id is that SPIFFE ID whatever id they claim; a peer that
// presents a worker identity may not call SynthesisService. A call without a certificate where
// one is needed is UNAUTHENTICATED, one with the wrong identity PERMISSION_DENIED; both are
// counted in rtdiff_auth_refused_total. Plaintext (loopback or --insecure): everyone may call
// everything and workers are known by the id they claim.
//
// Thread-safety: const methods, callable from any gRPC thread.
#ifndef RTDIFF_SERVER_ACCESS_POLICY_H_
#define RTDIFF_SERVER_ACCESS_POLICY_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace grpc {
class ServerContextBase;
}  // namespace grpc

namespace rtdiff::server {

class CoordinatorMetrics;

struct AccessPolicyOptions {
  bool require_identities = false;              // the gRPC port is TLS
  std::string worker_path_prefix = "/worker/";  // --worker-identity-prefix
  CoordinatorMetrics* metrics = nullptr;        // not owned; may be null
};

class AccessPolicy {
 public:
  explicit AccessPolicy(AccessPolicyOptions options) : options_(std::move(options)) {}

  // For WorkerGateway calls: the caller's worker identity (its SPIFFE ID), or "" when identities
  // are not required; UNAUTHENTICATED / PERMISSION_DENIED as above.
  [[nodiscard]] absl::StatusOr<std::string> AuthorizeWorker(
      const grpc::ServerContextBase& context) const;
  // For SynthesisService calls: PERMISSION_DENIED when the caller presents a worker identity.
  [[nodiscard]] absl::Status AuthorizeClient(const grpc::ServerContextBase& context) const;

 private:
  absl::Status Refuse(absl::Status status, const char* service) const;
  const AccessPolicyOptions options_;
};

}  // namespace rtdiff::server

#endif  // RTDIFF_SERVER_ACCESS_POLICY_H_
