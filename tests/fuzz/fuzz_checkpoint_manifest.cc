// VerifyCheckpointManifest on an arbitrary manifest.json (beside a tiny state pool and loss log
// it may or may not describe): errors naming the file and field, never a crash.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/checkpoint/checkpoint_manifest.h"

namespace {

const std::string& Dir() {
  static const std::string* dir = [] {
    auto* d = new std::string((std::filesystem::temp_directory_path() /
                               ("rtdiff_fuzz_manifest_" + std::to_string(::getpid())))
                                  .string());
    std::filesystem::create_directories(*d);
    std::ofstream(*d + "/state_pool.bin", std::ios::binary) << std::string(17, '\0');
    std::ofstream(*d + "/loss_log.csv") << "step,loss,lr\n1,0.5,0.001\n";
    return d;
  }();
  return *dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  {
    std::ofstream out(Dir() + "/manifest.json", std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  (void)rtdiff::VerifyCheckpointManifest(Dir());
  return 0;
}
