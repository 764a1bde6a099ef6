#include "server/access_policy.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "server/metrics.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff::server {
namespace {

namespace fs = std::filesystem;

constexpr char kTrainer[] = "trainer-0123456789abcdef";
constexpr char kCi[] = "ci-00112233445566778899";

// A plaintext policy (no identities) with a token file the test rewrites.
class AccessPolicyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = scratch_.Path("tokens");
    Write(std::string("trainer ") + kTrainer + " models=umaze quota=2\nci " + kCi +
          " models=* quota=1\n");
    auto tokens = AuthTokens::Open(path_, absl::ZeroDuration());
    ASSERT_TRUE(tokens.ok()) << tokens.status();
    tokens_ = *std::move(tokens);
    AccessPolicyOptions options;
    options.tokens = tokens_.get();
    options.metrics = &metrics_;
    policy_ = std::make_unique<AccessPolicy>(options);
  }
  void Write(const std::string& text) {
    std::ofstream(path_ + ".new") << text;
    fs::rename(path_ + ".new", path_);  // a new file, as a Secret update makes
  }
  std::shared_ptr<const TokenGrant> Grant(const char* token) { return *tokens_->Find(token); }

  testing::ScratchDir scratch_{"server_access_policy"};
  std::string path_;
  CoordinatorMetrics metrics_;
  std::unique_ptr<AuthTokens> tokens_;
  std::unique_ptr<AccessPolicy> policy_;
};

// What the gate decides from a call's headers alone, before its body is read.
TEST_F(AccessPolicyTest, HeadersDecideEveryServiceBeforeTheBody) {
  const std::string bearer = std::string("Bearer ") + kTrainer;
  struct Case {
    const char* method;
    std::string authorization;
    absl::StatusCode expected;
  };
  const std::vector<Case> cases = {
      {"/rtdiff.v1.SynthesisService/Synthesize", "", absl::StatusCode::kUnauthenticated},
      {"/rtdiff.v1.SynthesisService/Synthesize", "Bearer not-a-token-here-at-all",
       absl::StatusCode::kUnauthenticated},
      {"/rtdiff.v1.SynthesisService/Synthesize", kTrainer, absl::StatusCode::kUnauthenticated},
      {"/rtdiff.v1.SynthesisService/Synthesize", bearer, absl::StatusCode::kOk},
      {"/rtdiff.v1.SynthesisService/ListModels", bearer, absl::StatusCode::kOk},
      {"/grpc.health.v1.Health/Check", "", absl::StatusCode::kUnauthenticated},
      {"/grpc.health.v1.Health/Check", bearer, absl::StatusCode::kOk},
      {"/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", bearer,
       absl::StatusCode::kUnimplemented},                               // off without --reflection
      {"/rtdiff.v1.WorkerGateway/Connect", "", absl::StatusCode::kOk},  // the handler checks
      {"/some.Unknown/Method", bearer, absl::StatusCode::kUnimplemented},
      {"", "", absl::StatusCode::kUnimplemented},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(policy_->AdmitCall(c.method, nullptr, c.authorization).code(), c.expected)
        << c.method << " with '" << c.authorization << "'";
  }
}

TEST_F(AccessPolicyTest, WithoutTokensHealthIsOpenAndUnknownMethodsStillRefused) {
  AccessPolicy open(AccessPolicyOptions{});
  EXPECT_TRUE(open.AdmitCall("/grpc.health.v1.Health/Check", nullptr, "").ok());
  EXPECT_TRUE(open.AdmitCall("/rtdiff.v1.SynthesisService/Synthesize", nullptr, "").ok());
  EXPECT_EQ(open.AdmitCall("/x.Y/Z", nullptr, "").code(), absl::StatusCode::kUnimplemented);
}

TEST_F(AccessPolicyTest, RemovingATokenRevokesItsOpenStreamsAndOnlyThose) {
  std::vector<absl::Status> trainer_ends, ci_ends;
  auto trainer = policy_->AcquireStream(Grant(kTrainer), "umaze@1",
                                        [&](const absl::Status& s) { trainer_ends.push_back(s); });
  auto ci = policy_->AcquireStream(Grant(kCi), "umaze@1",
                                   [&](const absl::Status& s) { ci_ends.push_back(s); });
  ASSERT_TRUE(trainer.ok() && ci.ok());
  EXPECT_EQ(policy_->Recheck(), 0);  // nothing changed

  Write(std::string("ci ") + kCi + " models=* quota=1\n");  // trainer's token removed
  EXPECT_EQ(policy_->Recheck(), 1);
  ASSERT_EQ(trainer_ends.size(), 1u);
  EXPECT_EQ(trainer_ends[0].code(), absl::StatusCode::kPermissionDenied);
  EXPECT_NE(trainer_ends[0].message().find("client trainer was revoked"), std::string::npos)
      << trainer_ends[0];
  EXPECT_TRUE(ci_ends.empty());
  EXPECT_EQ(policy_->Recheck(), 0);  // counted once; the stream, still open, is pressed again
  ASSERT_EQ(trainer_ends.size(), 2u);
  EXPECT_EQ(trainer_ends[1], trainer_ends[0]);
  EXPECT_NE(metrics_.Scrape().find("rtdiff_streams_revoked_total 1"), std::string::npos);

  Write(std::string("ci ") + kCi + " models=maze quota=1\n");  // ci may no longer read umaze
  EXPECT_EQ(policy_->Recheck(), 1);
  ASSERT_EQ(ci_ends.size(), 1u);
  EXPECT_NE(ci_ends[0].message().find("may no longer read model 'umaze@1'"), std::string::npos)
      << ci_ends[0];
}

TEST_F(AccessPolicyTest, AnUnreadableTokenFileRefusesEveryoneAndEndsOpenStreams) {
  std::vector<absl::Status> ends;
  auto stream = policy_->AcquireStream(Grant(kTrainer), "umaze",
                                       [&](const absl::Status& s) { ends.push_back(s); });
  ASSERT_TRUE(stream.ok());
  Write("trainer not-a-valid-line\n");
  EXPECT_EQ(policy_->Recheck(), 1);
  ASSERT_EQ(ends.size(), 1u);
  EXPECT_EQ(ends[0].code(), absl::StatusCode::kUnavailable) << ends[0];
  const std::string bearer = std::string("Bearer ") + kCi;
  EXPECT_EQ(policy_->AdmitCall("/rtdiff.v1.SynthesisService/Synthesize", nullptr, bearer).code(),
            absl::StatusCode::kUnavailable);
  EXPECT_NE(metrics_.Scrape().find("rtdiff_auth_tokens_healthy 0"), std::string::npos);

  Write(std::string("ci ") + kCi + " models=* quota=1\n");
  policy_->Recheck();
  EXPECT_TRUE(policy_->AdmitCall("/rtdiff.v1.SynthesisService/Synthesize", nullptr, bearer).ok());
  EXPECT_NE(metrics_.Scrape().find("rtdiff_auth_tokens_healthy 1"), std::string::npos);
}

TEST_F(AccessPolicyTest, AReleasedStreamIsNeitherRevokedNorCountedAgainstTheQuota) {
  int revoked = 0;
  for (int i = 0; i < 3; ++i) {  // quota 2: released leases free their slot
    auto a =
        policy_->AcquireStream(Grant(kTrainer), "umaze", [&](const absl::Status&) { ++revoked; });
    auto b =
        policy_->AcquireStream(Grant(kTrainer), "umaze", [&](const absl::Status&) { ++revoked; });
    ASSERT_TRUE(a.ok() && b.ok());
    // A refused third is never registered for revocation.
    EXPECT_EQ(policy_->AcquireStream(Grant(kTrainer), "umaze", nullptr).status().code(),
              absl::StatusCode::kResourceExhausted);
  }
  Write(std::string("ci ") + kCi + " models=* quota=1\n");
  EXPECT_EQ(policy_->Recheck(), 0);
  EXPECT_EQ(revoked, 0);
}

}  // namespace
}  // namespace rtdiff::server
