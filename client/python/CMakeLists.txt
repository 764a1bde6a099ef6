# The `rtdiff` Python package, importable from the build tree: <build>/python holds a copy of
# rtdiff/*.py and the stubs of proto/rtdiff/v1/synthesis.proto generated with the system protoc
# and grpc_python_plugin (PYTHONPATH=<build>/python /usr/bin/python3 -c 'import rtdiff').
# `pip install client/python` generates the same stubs (setup.py).
find_program(RTDIFF_PROTOC protoc)
find_program(RTDIFF_GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(NOT RTDIFF_PROTOC OR NOT RTDIFF_GRPC_PYTHON_PLUGIN)
  message(STATUS "rtdiff Python package: skipped (needs protoc and grpc_python_plugin: "
                 "apt-get install protobuf-compiler protobuf-compiler-grpc)")
  return()
endif()
set(_out ${PROJECT_BINARY_DIR}/python)
set(_proto ${PROJECT_SOURCE_DIR}/proto/rtdiff/v1/synthesis.proto)
file(GLOB _sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rtdiff/*.py)
set(_copies)
foreach(_src IN LISTS _sources)
  get_filename_component(_name ${_src} NAME)
  add_custom_command(OUTPUT ${_out}/rtdiff/${_name}
    COMMAND ${CMAKE_COMMAND} -E copy ${_src} ${_out}/rtdiff/${_name}
    DEPENDS ${_src} VERBATIM)
  list(APPEND _copies ${_out}/rtdiff/${_name})
endforeach()
add_custom_command(
  OUTPUT ${_out}/rtdiff/v1/synthesis_pb2.py ${_out}/rtdiff/v1/synthesis_pb2_grpc.py
         ${_out}/rtdiff/v1/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_out}/rtdiff/v1
  COMMAND ${RTDIFF_PROTOC} -I ${PROJECT_SOURCE_DIR}/proto --python_out=${_out}
          --grpc_python_out=${_out}
          --plugin=protoc-gen-grpc_python=${RTDIFF_GRPC_PYTHON_PLUGIN} ${_proto}
  COMMAND ${CMAKE_COMMAND} -E touch ${_out}/rtdiff/v1/__init__.py
  DEPENDS ${_proto} VERBATIM)
add_custom_target(rtdiff_python ALL DEPENDS ${_copies} ${_out}/rtdiff/v1/synthesis_pb2.py)
