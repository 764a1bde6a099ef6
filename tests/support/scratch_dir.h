// A fresh directory under the system's temp directory for one test (or one test suite), removed
// with everything in it when the object goes out of scope.
#ifndef RTDIFF_TESTS_SUPPORT_SCRATCH_DIR_H_
#define RTDIFF_TESTS_SUPPORT_SCRATCH_DIR_H_

#include <filesystem>
#include <string>

namespace rtdiff {
namespace testing {

class ScratchDir {
 public:
  // <temp>/rtdiff_<prefix>_<pid>[_<test name>]: the running test's name is part of the path when
  // one is running (SetUp), not when a suite is being set up (SetUpTestSuite). A directory left
  // by an earlier crashed run under the same name is removed first.
  explicit ScratchDir(const std::string& prefix);
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  // The path of `name` inside the directory, as a string.
  std::string Path(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace testing
}  // namespace rtdiff

#endif  // RTDIFF_TESTS_SUPPORT_SCRATCH_DIR_H_
