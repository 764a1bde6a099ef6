#include "common/base/heap_tuning.h"

#include <malloc.h>

namespace rtdiff {

void KeepLargeBuffersInHeap() {
  ::mallopt(M_MMAP_THRESHOLD, 256 << 20);
  ::mallopt(M_TRIM_THRESHOLD, 512 << 20);
}

}  // namespace rtdiff
