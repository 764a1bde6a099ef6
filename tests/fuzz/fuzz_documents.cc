// ParseCbor / ParseJson and the typed field reader on arbitrary bytes: errors, never a crash
// (the OOD detector, the state feature map and the manifest all go through them).
#include <cstddef>
#include <cstdint>
#include <string>

#include "common/base/doc_fields.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  for (const auto& doc : {rtdiff::ParseCbor(bytes, "fuzz.bin"), rtdiff::ParseJson(bytes, "fuzz")}) {
    if (!doc.ok() || !doc->is_object()) continue;
    rtdiff::DocFields fields("fuzz", *doc);
    (void)fields.ExpectFormat("rtdiff-fuzz", 1);
    (void)fields.Int("n");
    (void)fields.Uint("u");
    (void)fields.Number("x", /*null_is_nan=*/true);
    (void)fields.String("a.b");
    (void)fields.Bool("flag");
    (void)fields.Bytes("raw");
    (void)fields.Numbers<float>("v");
    (void)fields.Numbers<int64_t>("w", 3);
  }
  return 0;
}
