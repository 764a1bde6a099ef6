add_subdirectory(support)
add_subdirectory(common)
add_subdirectory(client)
add_subdirectory(worker)
add_subdirectory(server)
add_subdirectory(e2e)

# The include-layer check (scripts/check_layers.py), on the tree and on a planted violation.
add_test(NAME CheckLayers COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers_test.sh)
set_tests_properties(CheckLayers PROPERTIES LABELS fast)
