# Process utilities: LibTorch / BLAS thread configuration (torch-free header), the worker's
# GET /metrics server, child processes with a line-read stdout (benchmarks, end-to-end tests).
rtdiff_cc_library(NAME rtdiff_runtime
  SRCS compute_threads.cc metrics_http_server.cc child_process.cc
  PUBLIC_DEPS rtdiff::base absl::status absl::statusor
  DEPS absl::strings ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})
