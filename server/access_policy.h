// AccessPolicy: who may call which coordinator service (docs/security.md).
//
// With TLS (identities required), a worker is a peer whose verified certificate carries a SPIFFE
// ID with a path starting `worker_path_prefix` (spiffe://rtdiff/worker/w1): only such peers may
// call WorkerGateway, and their worker id is prefixed with that SPIFFE ID ("<id>#<claimed id>",
// so one certificate cannot replace another's registrations); a peer that
// presents a worker identity may not call SynthesisService. A call without a certificate where
// one is needed is UNAUTHENTICATED, one with the wrong identity PERMISSION_DENIED; both are
// counted in rtdiff_auth_refused_total. Plaintext (loopback or --insecure): everyone may call
// everything and workers are known by the id they claim.
//
// With `tokens` (--auth-tokens), every SynthesisService call must carry `authorization: Bearer
// TOKEN` of an entry (UNAUTHENTICATED otherwise); ListModels shows only the models the token may
// read, GetModel and Synthesize of another model are PERMISSION_DENIED, and a Synthesize beyond
// the token's quota of calls in flight is RESOURCE_EXHAUSTED. Without tokens any client may call.
//
// Thread-safety: const methods, callable from any gRPC thread.
#ifndef RTDIFF_SERVER_ACCESS_POLICY_H_
#define RTDIFF_SERVER_ACCESS_POLICY_H_

#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "server/auth_tokens.h"

namespace grpc {
class ServerContextBase;
}  // namespace grpc

namespace rtdiff::server {

class CoordinatorMetrics;

struct AccessPolicyOptions {
  bool require_identities = false;              // the gRPC port is TLS
  std::string worker_path_prefix = "/worker/";  // --worker-identity-prefix
  CoordinatorMetrics* metrics = nullptr;        // not owned; may be null
  AuthTokens* tokens = nullptr;                 // not owned; null = no token check
};

class AccessPolicy {
 public:
  explicit AccessPolicy(AccessPolicyOptions options) : options_(std::move(options)) {}

  // For WorkerGateway calls: the caller's worker identity (its SPIFFE ID), or "" when identities
  // are not required; UNAUTHENTICATED / PERMISSION_DENIED as above.
  [[nodiscard]] absl::StatusOr<std::string> AuthorizeWorker(
      const grpc::ServerContextBase& context) const;
  // For SynthesisService calls: PERMISSION_DENIED when the caller presents a worker identity;
  // with tokens, UNAUTHENTICATED without a valid one. The caller's grant (null without tokens).
  [[nodiscard]] absl::StatusOr<std::shared_ptr<const TokenGrant>> AuthorizeClient(
      const grpc::ServerContextBase& context) const;
  // PERMISSION_DENIED naming the client unless `grant` (null = anyone) may read `model`.
  [[nodiscard]] absl::Status AuthorizeModel(const TokenGrant* grant,
                                            const std::string& model) const;

  // One of the grant's Synthesize calls in flight, released when the lease is destroyed;
  // RESOURCE_EXHAUSTED naming the client when its quota is in use. A null grant always gets one.
  using RequestLease = std::shared_ptr<void>;
  [[nodiscard]] absl::StatusOr<RequestLease> AcquireRequest(
      const std::shared_ptr<const TokenGrant>& grant);

 private:
  absl::Status Refuse(absl::Status status, const char* service) const;
  const AccessPolicyOptions options_;
  absl::Mutex mu_;
  absl::flat_hash_map<std::string, int64_t> in_flight_ ABSL_GUARDED_BY(mu_);  // by client name
};

}  // namespace rtdiff::server

#endif  // RTDIFF_SERVER_ACCESS_POLICY_H_
