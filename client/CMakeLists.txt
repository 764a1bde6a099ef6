# The trainer's side, lowest first: the client library (lib/), the offline RL agents (rl/), the
# Python package (python/), and — after bench/, whose tools it runs — the `rtdiff` command line
# (cli/).
add_subdirectory(lib)
add_subdirectory(rl)
add_subdirectory(python)
