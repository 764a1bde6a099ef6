add_subdirectory(support)
add_subdirectory(common)
add_subdirectory(client)
add_subdirectory(worker)
add_subdirectory(server)
add_subdirectory(e2e)

# The include-layer check (scripts/check_layers.py), on the tree and on a planted violation.
add_test(NAME CheckLayers COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers_test.sh)
set_tests_properties(CheckLayers PROPERTIES LABELS fast)

# A short fault soak (tests/scripts/fault_soak.sh): 6 rounds, one fault each, seed 11 (every kind of
# fault but none: worker SIGTERM, coordinator SIGTERM, worker SIGKILL, worker SIGSTOP, coordinator
# SIGKILL twice), each round's file bit-identical to local synthesis. The bench runs 100.
add_test(NAME FaultSoakShort
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/scripts/fault_soak.sh ${CMAKE_BINARY_DIR} 6
          ${CMAKE_CURRENT_BINARY_DIR}/fault_soak)
set_tests_properties(FaultSoakShort PROPERTIES LABELS slow ENVIRONMENT RTDIFF_SOAK_SEED=11
  TIMEOUT 600)

# The Python client's suites (tests/python, Debian's pytest) against a real coordinator and
# worker; needs the rtdiff_python target (client/python) and the three binaries.
add_test(NAME PythonClient
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python/run_pytest.sh ${PROJECT_BINARY_DIR})
set_tests_properties(PythonClient PROPERTIES LABELS "e2e" TIMEOUT 600)
