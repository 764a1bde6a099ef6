#include "server/auth_tokens.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "tests/support/scratch_dir.h"

namespace rtdiff::server {
namespace {

namespace fs = std::filesystem;

constexpr char kGood[] =
    "# name token models quota\n"
    "\n"
    "trainer-a  aaaaaaaaaaaaaaaaaaaaaaaa  models=umaze,maze quota=4\n"
    "  ci\tbbbbbbbbbbbbbbbbbbbbbbbb\tmodels=*\tquota=1  \n";

TEST(AuthTokensTest, ParsesEntriesWithModelsAndQuotasAndKeepsNoToken) {
  auto entries = ParseAuthTokens(kGood, "tokens.txt");
  ASSERT_TRUE(entries.ok()) << entries.status();
  ASSERT_EQ(entries->size(), 2u);
  const TokenGrant& a = *(*entries)[0].grant;
  EXPECT_EQ(a.name, "trainer-a");
  EXPECT_EQ(a.models, (std::vector<std::string>{"umaze", "maze"}));
  EXPECT_EQ(a.quota, 4);
  EXPECT_TRUE(a.MayRead("umaze"));
  EXPECT_TRUE(a.MayRead("maze@3"));
  EXPECT_FALSE(a.MayRead("medium"));
  EXPECT_FALSE(a.MayRead("umaze2"));
  const TokenGrant& ci = *(*entries)[1].grant;
  EXPECT_TRUE(ci.models.empty());
  EXPECT_TRUE(ci.MayRead("anything@1"));
  EXPECT_EQ((*entries)[0].token_sha256.size(), 64u);
  EXPECT_EQ((*entries)[0].token_sha256.find("aaaa"), std::string::npos);
}

TEST(AuthTokensTest, EveryBadLineNamesFileAndLineButNeverTheToken) {
  const std::string token = "cccccccccccccccccccccccc";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"x " + token + " models=a", "expected `NAME TOKEN models=... quota=N`, got 3 fields"},
      {"bad/name " + token + " models=a quota=1", "the name must be"},
      {"x short models=a quota=1", "must be 16 to 256 printable characters"},
      {"x " + token + " model=a quota=1", "the third field must be models="},
      {"x " + token + " models=a,b/c quota=1", "model name 'b/c'"},
      {"x " + token + " models=a quota=0", "quota=N with N >= 1"},
      {"x " + token + " models=a quota=many", "quota=N with N >= 1"},
      {"x " + token + " models=a quota=1\nx dddddddddddddddddddddddd models=a quota=1",
       "name x repeats"},
      {"x " + token + " models=a quota=1\ny " + token + " models=a quota=1",
       "the token of y is another entry's too"},
  };
  for (const auto& [text, message] : cases) {
    SCOPED_TRACE(text);
    auto entries = ParseAuthTokens("# header\n" + text, "/etc/rtdiff/tokens");
    ASSERT_FALSE(entries.ok());
    EXPECT_EQ(entries.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(entries.status().message().find(message), absl::string_view::npos)
        << entries.status();
    EXPECT_EQ(entries.status().message().find("/etc/rtdiff/tokens:"), 0u) << entries.status();
    EXPECT_EQ(entries.status().message().find(token), absl::string_view::npos) << entries.status();
  }
  auto entries = ParseAuthTokens("# header\nx " + token + " models=a quota=0", "f");
  EXPECT_EQ(entries.status().message().find("f:2: "), 0u) << entries.status();
}

class AuthTokensFileTest : public ::testing::Test {
 protected:
  void SetUp() override { path_ = scratch_.Path("tokens"); }
  void Write(const std::string& text) {
    const std::string temp = path_ + ".new";
    std::ofstream(temp) << text;
    fs::rename(temp, path_);  // as a Secret update does: a new file
  }
  testing::ScratchDir scratch_{"server_auth_tokens"};
  std::string path_;
};

// The grant's name for `token`, "" when no entry has it, "UNAVAILABLE" while the file fails.
std::string NameOf(AuthTokens& tokens, const std::string& token) {
  absl::StatusOr<std::shared_ptr<const TokenGrant>> grant = tokens.Find(token);
  if (!grant.ok()) return absl::StatusCodeToString(grant.status().code());
  return *grant == nullptr ? "" : (*grant)->name;
}

TEST_F(AuthTokensFileTest, FindsTokensAndFollowsTheFileFailingClosedWhileItCannotBeRead) {
  Write(kGood);
  auto tokens = AuthTokens::Open(path_, absl::ZeroDuration());
  ASSERT_TRUE(tokens.ok()) << tokens.status();
  AuthTokens& t = **tokens;
  EXPECT_EQ(NameOf(t, "aaaaaaaaaaaaaaaaaaaaaaaa"), "trainer-a");
  EXPECT_EQ(NameOf(t, "bbbbbbbbbbbbbbbbbbbbbbbb"), "ci");
  EXPECT_EQ(NameOf(t, "aaaaaaaaaaaaaaaaaaaaaaa"), "");  // one character short
  EXPECT_EQ(NameOf(t, ""), "");
  const std::string ci_digest = (*t.Find("bbbbbbbbbbbbbbbbbbbbbbbb"))->token_sha256;
  EXPECT_EQ((*t.FindDigest(ci_digest))->name, "ci");

  Write("ci bbbbbbbbbbbbbbbbbbbbbbbb models=maze quota=2\n");     // trainer-a revoked
  EXPECT_EQ(NameOf(t, "aaaaaaaaaaaaaaaaaaaaaaaa"), "trainer-a");  // lookups never read the file
  t.Refresh();
  EXPECT_EQ(NameOf(t, "aaaaaaaaaaaaaaaaaaaaaaaa"), "");
  EXPECT_EQ((*t.Find("bbbbbbbbbbbbbbbbbbbbbbbb"))->quota, 2);
  EXPECT_TRUE(t.healthy());

  Write("ci bbbbbbbbbbbbbbbbbbbbbbbb models=maze\n");  // broken: every client refused
  t.Refresh();
  EXPECT_FALSE(t.healthy());
  EXPECT_EQ(NameOf(t, "bbbbbbbbbbbbbbbbbbbbbbbb"), "UNAVAILABLE");
  const absl::Status refused = t.FindDigest(ci_digest).status();
  EXPECT_EQ(refused.code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(refused.message().find(path_), std::string::npos) << "the path is the log's";
  Write(kGood);  // a good file again: admitted again
  t.Refresh();
  EXPECT_TRUE(t.healthy());
  EXPECT_EQ(NameOf(t, "bbbbbbbbbbbbbbbbbbbbbbbb"), "ci");
  fs::remove(path_);  // gone: refused too
  t.Refresh();
  EXPECT_EQ(NameOf(t, "bbbbbbbbbbbbbbbbbbbbbbbb"), "UNAVAILABLE");
}

TEST_F(AuthTokensFileTest, AMissingOrBrokenFileIsRefusedAtStartNamingIt) {
  auto missing = AuthTokens::Open(path_);
  EXPECT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find(path_), absl::string_view::npos) << missing.status();
  Write("x y\n");
  auto broken = AuthTokens::Open(path_);
  EXPECT_EQ(broken.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(broken.status().message().find(path_ + ":1:"), absl::string_view::npos)
      << broken.status();
}

}  // namespace
}  // namespace rtdiff::server
