// SHA-256 digests (OpenSSL EVP) as lowercase hex, for checkpoint files and anything else that is
// fetched or verified by digest.
//
// Thread-safety: both functions are reentrant and may run concurrently.
#ifndef RTDIFF_COMMON_BASE_SHA256_H_
#define RTDIFF_COMMON_BASE_SHA256_H_

#include <cstddef>
#include <string>

#include "absl/status/statusor.h"

namespace rtdiff {

// The 64-character lowercase hex digest of bytes [data, data + n). `data` may be null when n is 0.
// Throws std::bad_alloc only if OpenSSL cannot allocate its context.
std::string Sha256Hex(const void* data, size_t n);

// The digest of a file's contents, read in chunks (memory use is independent of the file size).
// NOT_FOUND naming `path` when it does not exist; FAILED_PRECONDITION naming it when it cannot be
// opened or read (e.g. it is a directory); INTERNAL if OpenSSL fails.
[[nodiscard]] absl::StatusOr<std::string> Sha256OfFile(const std::string& path);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_BASE_SHA256_H_
