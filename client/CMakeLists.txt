# The trainer's side, lowest first: the client library (lib/), the offline RL agents (rl/), the
# Python package (python/), the benchmarks (bench/), and the `rtdiff` command line (cli/), which
# runs all of them.
add_subdirectory(lib)
add_subdirectory(rl)
add_subdirectory(python)
add_subdirectory(bench)
add_subdirectory(cli)
