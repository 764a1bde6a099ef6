// ParseNpzDataset on arbitrary bytes (an `agent train --synthetic F.npz` file): a dataset that
// passes ValidateDataset or an INVALID_ARGUMENT / RESOURCE_EXHAUSTED naming the source, never a
// crash. The corpus holds numpy's savez_compressed output and rtdiff's own.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "common/data/dataset.h"
#include "common/data/npz_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const auto d = rtdiff::ParseNpzDataset(bytes, "fuzz.npz", int64_t{64} << 20);
  if (d.ok()) {
    if (!rtdiff::ValidateDataset(*d, "fuzz.npz").ok()) std::abort();
    return 0;
  }
  const absl::StatusCode code = d.status().code();
  if ((code != absl::StatusCode::kInvalidArgument &&
       code != absl::StatusCode::kResourceExhausted) ||
      d.status().message().rfind("fuzz.npz", 0) != 0) {
    std::fprintf(stderr, "unexpected error: %s\n", d.status().ToString().c_str());
    std::abort();
  }
  return 0;
}
