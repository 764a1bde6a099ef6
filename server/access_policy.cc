#include "server/access_policy.h"

#include <grpcpp/server_context.h>

#include "absl/strings/str_cat.h"
#include "common/rpc/transport.h"
#include "server/metrics.h"

namespace rtdiff::server {

absl::Status AccessPolicy::Refuse(absl::Status status, const char* service) const {
  if (options_.metrics != nullptr) options_.metrics->AuthRefused(status.code(), service);
  return status;
}

absl::StatusOr<std::string> AccessPolicy::AuthorizeWorker(
    const grpc::ServerContextBase& context) const {
  if (!options_.require_identities) return std::string();
  const std::shared_ptr<const grpc::AuthContext> auth = context.auth_context();
  const std::string id = auth == nullptr ? "" : PeerSpiffeId(*auth);
  if (id.empty()) {
    return Refuse(absl::UnauthenticatedError(absl::StrCat(
                      "WorkerGateway needs a worker certificate (a SPIFFE ID with path ",
                      options_.worker_path_prefix, "...) signed by the coordinator's CA")),
                  "worker_gateway");
  }
  if (!IsWorkerIdentity(id, options_.worker_path_prefix)) {
    return Refuse(absl::PermissionDeniedError(
                      absl::StrCat(id, " is not a worker identity (its path must start with ",
                                   options_.worker_path_prefix, ")")),
                  "worker_gateway");
  }
  return id;
}

absl::Status AccessPolicy::AuthorizeClient(const grpc::ServerContextBase& context) const {
  if (!options_.require_identities) return absl::OkStatus();
  const std::shared_ptr<const grpc::AuthContext> auth = context.auth_context();
  const std::string id = auth == nullptr ? "" : PeerSpiffeId(*auth);
  if (!id.empty() && IsWorkerIdentity(id, options_.worker_path_prefix)) {
    return Refuse(
        absl::PermissionDeniedError(absl::StrCat(id,
                                                 " is a worker identity; workers may not call "
                                                 "SynthesisService")),
        "synthesis");
  }
  return absl::OkStatus();
}

}  // namespace rtdiff::server
