# Generated protocol code, built once into one library (rtdiff_proto).
set(RTDIFF_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/rtdiff/v1/synthesis.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/rtdiff/v1/worker.proto)
set(RTDIFF_PROTO_OUT ${PROJECT_BINARY_DIR}/proto)
file(MAKE_DIRECTORY ${RTDIFF_PROTO_OUT})
find_program(RTDIFF_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(RTDIFF_PROTO_SRCS)
foreach(proto ${RTDIFF_PROTOS})
  file(RELATIVE_PATH rel ${CMAKE_CURRENT_SOURCE_DIR} ${proto})
  string(REGEX REPLACE "\\.proto$" "" base ${rel})
  set(outs
    ${RTDIFF_PROTO_OUT}/${base}.pb.cc ${RTDIFF_PROTO_OUT}/${base}.pb.h
    ${RTDIFF_PROTO_OUT}/${base}.grpc.pb.cc ${RTDIFF_PROTO_OUT}/${base}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${RTDIFF_PROTO_OUT}
      --grpc_out=${RTDIFF_PROTO_OUT}
      --plugin=protoc-gen-grpc=${RTDIFF_GRPC_CPP_PLUGIN}
      ${proto}
    DEPENDS ${proto} ${RTDIFF_PROTOS}
    COMMENT "protoc ${rel}")
  list(APPEND RTDIFF_PROTO_SRCS ${RTDIFF_PROTO_OUT}/${base}.pb.cc
                                ${RTDIFF_PROTO_OUT}/${base}.grpc.pb.cc)
endforeach()

add_library(rtdiff_proto STATIC ${RTDIFF_PROTO_SRCS})
add_library(rtdiff::proto ALIAS rtdiff_proto)
# SYSTEM: warnings in generated code (e.g. -Woverloaded-virtual in *.grpc.pb.h) are not ours.
target_include_directories(rtdiff_proto SYSTEM PUBLIC ${RTDIFF_PROTO_OUT})
target_link_libraries(rtdiff_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
