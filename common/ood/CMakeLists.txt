# OOD detector (docs/algorithm.md §5): k-means, state feature maps (contrastive encoder in LibTorch, used by
# .cc files only), per-cluster Mahalanobis, generation-length control. Torch-free public headers.
rtdiff_cc_library(NAME rtdiff_ood
  SRCS kmeans.cc state_features.cc contrastive_encoder.cc ood_detector.cc length_control.cc
  PUBLIC_DEPS rtdiff::data Eigen3::Eigen
  DEPS rtdiff::base ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
