#include "server/access_policy.h"

#include <grpcpp/server_context.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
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

absl::StatusOr<std::shared_ptr<const TokenGrant>> AccessPolicy::AuthorizeClient(
    const grpc::ServerContextBase& context) const {
  if (options_.require_identities) {
    const std::shared_ptr<const grpc::AuthContext> auth = context.auth_context();
    const std::string id = auth == nullptr ? "" : PeerSpiffeId(*auth);
    if (!id.empty() && IsWorkerIdentity(id, options_.worker_path_prefix)) {
      return Refuse(absl::PermissionDeniedError(absl::StrCat(
                        id, " is a worker identity; workers may not call SynthesisService")),
                    "synthesis");
    }
  }
  if (options_.tokens == nullptr) return std::shared_ptr<const TokenGrant>();
  const auto& metadata = context.client_metadata();
  const auto header = metadata.find("authorization");
  absl::string_view value = header == metadata.end()
                                ? absl::string_view()
                                : absl::string_view(header->second.data(), header->second.size());
  if (!absl::ConsumePrefix(&value, "Bearer ") || value.empty()) {
    return Refuse(absl::UnauthenticatedError(
                      "SynthesisService needs the metadata `authorization: Bearer TOKEN` (this "
                      "coordinator checks --auth-tokens)"),
                  "synthesis");
  }
  std::shared_ptr<const TokenGrant> grant = options_.tokens->Find(value);
  if (grant == nullptr) {
    return Refuse(absl::UnauthenticatedError("the bearer token is not one of --auth-tokens"),
                  "synthesis");
  }
  return grant;
}

absl::Status AccessPolicy::AuthorizeModel(const TokenGrant* grant, const std::string& model) const {
  if (grant == nullptr || grant->MayRead(model)) return absl::OkStatus();
  return Refuse(absl::PermissionDeniedError(
                    absl::StrCat("client ", grant->name, " may not read model '", model, "'")),
                "synthesis");
}

absl::StatusOr<AccessPolicy::RequestLease> AccessPolicy::AcquireRequest(
    const std::shared_ptr<const TokenGrant>& grant) {
  if (grant == nullptr) return RequestLease(nullptr, [](void*) {});
  {
    absl::MutexLock lock(&mu_);
    int64_t& n = in_flight_[grant->name];
    if (n >= grant->quota) {
      return absl::ResourceExhaustedError(absl::StrCat("client ", grant->name, " has ", n,
                                                       " Synthesize calls in flight, its quota"));
    }
    ++n;
  }
  const std::string name = grant->name;
  return RequestLease(nullptr, [this, name](void*) {
    absl::MutexLock lock(&mu_);
    if (--in_flight_[name] == 0) in_flight_.erase(name);
  });
}

}  // namespace rtdiff::server
