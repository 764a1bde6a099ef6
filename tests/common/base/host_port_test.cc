#include "common/base/host_port.h"

#include <gtest/gtest.h>

namespace rtdiff {
namespace {

TEST(HostPortTest, AcceptsHostColonPort) {
  struct Case {
    const char* address;
    const char* host;
    int port;
  };
  for (const Case& c :
       {Case{"0.0.0.0:50051", "0.0.0.0", 50051}, Case{"localhost:0", "localhost", 0},
        Case{"[::]:8080", "[::]", 8080}, Case{"127.0.0.1:65535", "127.0.0.1", 65535}}) {
    auto parsed = ParseHostPort(c.address, "--listen");
    ASSERT_TRUE(parsed.ok()) << c.address << ": " << parsed.status();
    EXPECT_EQ(parsed->host, c.host);
    EXPECT_EQ(parsed->port, c.port);
  }
}

TEST(HostPortTest, RejectsAnythingElseNamingTheFlag) {
  for (const char* bad : {"", "50051", ":50051", "host:", "host:65536", "host:12a", "::1:80",
                          "[::1:80", "host:123456"}) {
    const absl::Status status = ValidateHostPort(bad, "--listen");
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(status.message().find("--listen"), std::string::npos) << bad;
  }
}

TEST(HostPortTest, MinPortExcludesPortZeroForAddressesToDial) {
  EXPECT_TRUE(ParseHostPort("localhost:0", "--listen").ok());
  const absl::Status status = ValidateHostPort("localhost:0", "--coordinator", /*min_port=*/1);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("--coordinator"), std::string::npos) << status;
  EXPECT_NE(status.message().find("1..65535"), std::string::npos) << status;
  EXPECT_TRUE(ParseHostPort("10.0.0.1:1", "--coordinator", 1).ok());
}

}  // namespace
}  // namespace rtdiff
