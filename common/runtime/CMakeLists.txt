# Process utilities: the GET /metrics HTTP server (torch-free: the coordinator serves its metrics
# with it too), LibTorch / BLAS thread configuration (torch-free header), child processes with a
# line-read stdout (benchmarks, end-to-end tests).
rtdiff_cc_library(NAME rtdiff_metrics_http
  SRCS metrics_http_server.cc
  PUBLIC_DEPS rtdiff::base absl::status absl::statusor
  DEPS absl::strings)
rtdiff_cc_library(NAME rtdiff_runtime
  SRCS compute_threads.cc child_process.cc
  PUBLIC_DEPS absl::status absl::statusor
  DEPS absl::strings ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})
