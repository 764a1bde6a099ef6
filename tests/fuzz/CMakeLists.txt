# libFuzzer targets for every parser that takes bytes from outside (docs/security.md): the
# CBOR/JSON reader, the checkpoint manifest, SynthesizeRequest admission, worker results, the OOD
# detector file (links LibTorch through rtdiff::ood), D4RL HDF5 files and SynthER .npz files.
# Built only with -DRTDIFF_FUZZ=ON and clang (scripts/fuzz.sh); each has a small corpus in
# corpus/<target>/.
function(rtdiff_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  add_executable(${name} ${name}.cc)
  _rtdiff_common_setup(${name})
  _rtdiff_tree_includes(${name})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endfunction()

rtdiff_fuzz_target(fuzz_documents DEPS rtdiff::base)
rtdiff_fuzz_target(fuzz_checkpoint_manifest DEPS rtdiff::checkpoint_manifest)
rtdiff_fuzz_target(fuzz_synthesize_request DEPS rtdiff::server)
rtdiff_fuzz_target(fuzz_worker_result DEPS rtdiff::server)
rtdiff_fuzz_target(fuzz_ood_detector DEPS rtdiff::ood)
rtdiff_fuzz_target(fuzz_d4rl_file DEPS rtdiff::hdf5 hdf5::hdf5_cpp hdf5::hdf5)
rtdiff_fuzz_target(fuzz_npz DEPS rtdiff::npz)
