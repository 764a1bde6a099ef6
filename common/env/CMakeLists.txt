# What an environment is, without its simulator (layouts, the registry, the known reward
# function, the illustrative 2-D danger strip), then the MuJoCo part: the Environment interface,
# the Maze2D and locomotion simulators, the waypoint controller, D4RL-procedure datasets and
# policy evaluation.
rtdiff_cc_library(NAME rtdiff_env_spec
  SRCS maze_layout.cc env_registry.cc env_reward.cc danger_strip_env.cc
  PUBLIC_DEPS rtdiff::base rtdiff::data absl::str_format)

rtdiff_cc_library(NAME rtdiff_env
  SRCS mjcf_compile.cc environment.cc maze2d_env.cc locomotion_models.cc locomotion_env.cc
       waypoint_controller.cc maze2d_dataset_generator.cc policy_evaluation.cc
  PUBLIC_DEPS rtdiff::base rtdiff::data rtdiff::env_spec
  DEPS mujoco::mujoco)
