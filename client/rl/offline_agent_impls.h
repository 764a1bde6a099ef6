// Constructors of the two OfflineAgent implementations (td3_bc_agent.cc, iql_agent.cc); used by
// CreateOfflineAgent. `options` has passed ValidateAgentOptions.
#ifndef RTDIFF_CLIENT_RL_OFFLINE_AGENT_IMPLS_H_
#define RTDIFF_CLIENT_RL_OFFLINE_AGENT_IMPLS_H_

#include <memory>

#include "client/rl/offline_agent.h"

namespace rtdiff::agent {

std::unique_ptr<OfflineAgent> MakeTd3BcAgent(const AgentOptions& options);
std::unique_ptr<OfflineAgent> MakeIqlAgent(const AgentOptions& options);

}  // namespace rtdiff::agent

#endif  // RTDIFF_CLIENT_RL_OFFLINE_AGENT_IMPLS_H_
