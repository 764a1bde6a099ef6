#include "common/base/sha256.h"

#include <openssl/evp.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <new>
#include <vector>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

struct DigestContextDeleter {
  void operator()(EVP_MD_CTX* ctx) const { EVP_MD_CTX_free(ctx); }
};
using DigestContext = std::unique_ptr<EVP_MD_CTX, DigestContextDeleter>;

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

std::string ToHex(const unsigned char* bytes, unsigned int n) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex(2 * n, '0');
  for (unsigned int i = 0; i < n; ++i) {
    hex[2 * i] = kDigits[bytes[i] >> 4];
    hex[2 * i + 1] = kDigits[bytes[i] & 0xf];
  }
  return hex;
}

}  // namespace

std::string Sha256Hex(const void* data, size_t n) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  static const unsigned char kEmpty = 0;
  // EVP_Digest only fails on allocation failure; treat that like any other bad_alloc.
  if (EVP_Digest(data != nullptr ? data : &kEmpty, n, digest, &length, EVP_sha256(), nullptr) !=
      1) {
    throw std::bad_alloc();
  }
  return ToHex(digest, length);
}

absl::StatusOr<std::string> Sha256OfFile(const std::string& path) {
  errno = 0;
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "rb"));
  if (file == nullptr) {
    const int err = errno;
    const std::string what = absl::StrCat(path, ": cannot open: ", std::strerror(err));
    return err == ENOENT ? absl::NotFoundError(what) : absl::FailedPreconditionError(what);
  }
  DigestContext ctx(EVP_MD_CTX_new());
  if (ctx == nullptr || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) {
    return absl::InternalError(absl::StrCat(path, ": OpenSSL could not start a SHA-256 digest"));
  }
  std::vector<unsigned char> buffer(1 << 16);
  while (true) {
    const size_t n = std::fread(buffer.data(), 1, buffer.size(), file.get());
    if (n > 0 && EVP_DigestUpdate(ctx.get(), buffer.data(), n) != 1) {
      return absl::InternalError(absl::StrCat(path, ": OpenSSL SHA-256 update failed"));
    }
    if (n < buffer.size()) break;
  }
  if (std::ferror(file.get())) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": read error: ", std::strerror(errno)));
  }
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_DigestFinal_ex(ctx.get(), digest, &length) != 1) {
    return absl::InternalError(absl::StrCat(path, ": OpenSSL SHA-256 finalisation failed"));
  }
  return ToHex(digest, length);
}

}  // namespace rtdiff
