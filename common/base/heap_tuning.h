// Heap tuning for programs that allocate and free the same large buffers over and over.
//
// glibc serves allocations above M_MMAP_THRESHOLD (128 KiB at start, raised dynamically) with
// mmap and returns them with munmap, and trims the heap top above M_TRIM_THRESHOLD; a loop that
// frees and reallocates buffers of hundreds of KiB then pays a page fault per 4 KiB page on every
// iteration. KeepLargeBuffersInHeap() raises both thresholds (mmap above 256 MiB, trim above
// 512 MiB) so such buffers are reused from the heap. Measured: synthesis jobs in rtdiff-worker
// (`rtdiff bench service`) and agent updates, whose LibTorch tensors of 0.25–0.5 MiB are freed and
// reallocated every update (`rtdiff bench agent`); both in docs/performance.md.
//
// Thread-safety: call once at program start, before other threads allocate.
#ifndef RTDIFF_COMMON_BASE_HEAP_TUNING_H_
#define RTDIFF_COMMON_BASE_HEAP_TUNING_H_

namespace rtdiff {

void KeepLargeBuffersInHeap();

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_BASE_HEAP_TUNING_H_
