#include "common/runtime/compute_threads.h"

#include <ATen/Parallel.h>
#include <dlfcn.h>
#include <limits.h>
#include <stdlib.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <thread>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

using SetThreadsFn = void (*)(int);
using GetIntFn = int (*)();
using GetConfigFn = char* (*)();

// OpenBLAS's entry points when the process has OpenBLAS loaded (LibTorch links it), else nullptr.
template <typename Fn>
Fn FindSymbol(const char* name) {
  return reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, name));
}

// The real path of the shared object that provides sgemm_, the routine LibTorch's float matrix
// products call (resolved the way the dynamic linker resolved LibTorch's reference), or "".
std::string SgemmProvider() {
  void* sgemm = dlsym(RTLD_DEFAULT, "sgemm_");
  Dl_info info{};
  if (sgemm == nullptr || dladdr(sgemm, &info) == 0 || info.dli_fname == nullptr) return "";
  char resolved[PATH_MAX];
  return realpath(info.dli_fname, resolved) != nullptr ? resolved : info.dli_fname;
}

// True when OpenBLAS is loaded AND runs sgemm. Debian's LibTorch links libopenblas.so.0 directly
// but takes sgemm_ from libblas.so.3, which update-alternatives may point at the reference BLAS:
// then OpenBLAS's entry points exist while the products run elsewhere.
bool SgemmIsOpenBlas() {
  if (FindSymbol<SetThreadsFn>("openblas_set_num_threads") == nullptr) return false;
  std::string provider = SgemmProvider();
  std::transform(provider.begin(), provider.end(), provider.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return provider.find("openblas") != std::string::npos;
}

std::atomic<int> configured_threads{0};
std::atomic<bool> interop_set{false};

int OnlineCores() {
  const unsigned cores = std::thread::hardware_concurrency();
  return cores > 0 ? static_cast<int>(cores) : 1;
}

}  // namespace

absl::Status ConfigureComputeThreads(int threads) {
  if (threads > 1024) {
    return absl::InvalidArgumentError(absl::StrCat("threads must be <= 1024, got ", threads));
  }
  const int n = threads > 0 ? threads : OnlineCores();
  try {
    if (!interop_set.exchange(true)) at::set_num_interop_threads(1);
    if (SgemmIsOpenBlas()) {
      FindSymbol<SetThreadsFn>("openblas_set_num_threads")(n);
      at::set_num_threads(1);
    } else {
      at::set_num_threads(n);
    }
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("LibTorch rejected the thread setting: ", e.what_without_backtrace()));
  }
  configured_threads.store(n);
  return absl::OkStatus();
}

int ConfiguredComputeThreads() { return configured_threads.load(); }

int BlasThreadCount() {
  const auto get = FindSymbol<GetIntFn>("openblas_get_num_threads");
  return get != nullptr && SgemmIsOpenBlas() ? get() : -1;
}

std::string BlasDescription() {
  const auto get_config = FindSymbol<GetConfigFn>("openblas_get_config");
  if (get_config == nullptr || !SgemmIsOpenBlas()) {
    const std::string provider = SgemmProvider();
    return absl::StrCat("unknown BLAS (sgemm_ from ", provider.empty() ? "?" : provider,
                        ", not OpenBLAS) — reference BLAS is ~40x slower, install "
                        "libopenblas0-pthread");
  }
  std::string config = get_config();
  while (!config.empty() && config.back() == ' ') config.pop_back();
  const auto get_parallel = FindSymbol<GetIntFn>("openblas_get_parallel");
  const int parallel = get_parallel != nullptr ? get_parallel() : -1;
  const char* model = parallel == 0   ? "sequential"
                      : parallel == 1 ? "pthread"
                      : parallel == 2 ? "OpenMP"
                                      : "unknown threading";
  const int threads = BlasThreadCount();
  return absl::StrCat(config, " (", model, "), ", threads, threads == 1 ? " thread" : " threads");
}

}  // namespace rtdiff
