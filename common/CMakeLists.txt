# The engine: no gRPC in here.

rtdiff_cc_library(NAME rtdiff_base
  SRCS rng.cc dataset.cc statistics.cc noise_control.cc heap_tuning.cc transition_batch.cc
       durable_file.cc
  PUBLIC_DEPS absl::status absl::statusor absl::strings)

# What a synthesis request may set; torch-free, so the coordinator validates requests with it.
rtdiff_cc_library(NAME rtdiff_synthesis_options SRCS synthesis_options.cc PUBLIC_DEPS rtdiff_base)

rtdiff_cc_library(NAME rtdiff_data
  SRCS d4rl_hdf5.cc synthetic_file.cc
  PUBLIC_DEPS rtdiff_base
  DEPS hdf5::hdf5_cpp hdf5::hdf5)

# What an environment is, without its simulator: layouts, the registry, the known reward function.
rtdiff_cc_library(NAME rtdiff_env_spec
  SRCS maze_layout.cc env_registry.cc env_reward.cc
  PUBLIC_DEPS rtdiff_base absl::str_format)

rtdiff_cc_library(NAME rtdiff_env
  SRCS maze2d_env.cc waypoint_controller.cc maze2d_dataset_generator.cc policy_evaluation.cc
  PUBLIC_DEPS rtdiff_env_spec
  DEPS mujoco::mujoco)

# The diffusion engine (LibTorch CPU). Torch stays out of every header outside this list's
# denoiser.h / edm.h / diffusion_model_internal.h.
rtdiff_cc_library(NAME rtdiff_windows
  SRCS trajectory_windows.cc window_encoding.cc normalizer.cc diffusion_config.cc
  PUBLIC_DEPS rtdiff_base)

rtdiff_cc_library(NAME rtdiff_diffusion
  SRCS denoiser.cc edm.cc diffusion_model.cc trainer.cc
  PUBLIC_DEPS rtdiff_windows ${TORCH_LIBRARIES})

# Checkpoint directories (manifest, weights, state pool, loss log), verified by sha256: the
# torch-free manifest part, then the part that saves and loads the model's weights.
find_package(OpenSSL REQUIRED)
rtdiff_cc_library(NAME rtdiff_checkpoint_manifest
  SRCS checkpoint_manifest.cc sha256.cc
  PUBLIC_DEPS rtdiff_windows
  DEPS nlohmann_json::nlohmann_json OpenSSL::Crypto)

rtdiff_cc_library(NAME rtdiff_checkpoint
  SRCS checkpoint.cc
  PUBLIC_DEPS rtdiff_checkpoint_manifest rtdiff_diffusion)

# LibTorch / BLAS thread configuration (once at program start); torch-free header.
rtdiff_cc_library(NAME rtdiff_compute
  SRCS compute_threads.cc
  PUBLIC_DEPS absl::status
  DEPS ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})

# OOD detector (design §1.5): k-means, state feature maps (contrastive encoder in LibTorch, used by
# .cc files only), per-cluster Mahalanobis, generation-length control. Torch-free public headers.
rtdiff_cc_library(NAME rtdiff_ood
  SRCS kmeans.cc state_features.cc contrastive_encoder.cc ood_detector.cc length_control.cc
  PUBLIC_DEPS rtdiff_base Eigen3::Eigen
  DEPS ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)

rtdiff_cc_library(NAME rtdiff_synthesis
  SRCS synthesizer.cc
  PUBLIC_DEPS rtdiff_checkpoint rtdiff_ood rtdiff_diffusion rtdiff_env_spec rtdiff_synthesis_options
  DEPS rtdiff_data)

# Judging synthetic data against its dataset (design §1.7): KS, correlations, model error against
# the real simulator, transition types, trajectory lengths. Torch-free header.
rtdiff_cc_library(NAME rtdiff_analysis
  SRCS synthesis_analysis.cc simulator_correction.cc
  PUBLIC_DEPS rtdiff_synthesis rtdiff_env)

# The illustrative 2-D danger-strip task and its gapped dataset (design §1.7); no MuJoCo.
rtdiff_cc_library(NAME rtdiff_danger_strip SRCS danger_strip_env.cc PUBLIC_DEPS rtdiff_base)

# GET /metrics over plain sockets, for rtdiff-coordinator and rtdiff-worker (prometheus-cpp's
# Exposer cannot start its threads next to LibTorch: see metrics_http_server.h).
rtdiff_cc_library(NAME rtdiff_metrics_http SRCS metrics_http_server.cc
  PUBLIC_DEPS absl::status absl::statusor DEPS absl::strings)

# Child processes with a line-read stdout (the service benchmark and the end-to-end tests).
rtdiff_cc_library(NAME rtdiff_process SRCS child_process.cc)
