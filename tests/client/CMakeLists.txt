add_subdirectory(lib)
add_subdirectory(rl)
add_subdirectory(cli)
