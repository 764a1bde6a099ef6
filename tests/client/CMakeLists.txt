add_subdirectory(rl)
add_subdirectory(cli)
