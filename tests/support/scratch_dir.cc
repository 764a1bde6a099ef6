#include "tests/support/scratch_dir.h"

#include <unistd.h>

#include <system_error>

#include "gtest/gtest.h"

namespace rtdiff {
namespace testing {

namespace fs = std::filesystem;

ScratchDir::ScratchDir(const std::string& prefix) {
  std::string name = "rtdiff_" + prefix + "_" + std::to_string(::getpid());
  if (const ::testing::TestInfo* test = ::testing::UnitTest::GetInstance()->current_test_info()) {
    name += std::string("_") + test->name();
  }
  path_ = fs::temp_directory_path() / name;
  fs::remove_all(path_);
  fs::create_directories(path_);
}

ScratchDir::~ScratchDir() {
  std::error_code ignored;  // a test that made a file unremovable must not abort the run
  fs::remove_all(path_, ignored);
}

}  // namespace testing
}  // namespace rtdiff
