rtdiff_cc_test(NAME synthesis_client_test SRCS synthesis_client_test.cc
  DEPS rtdiff::client rtdiff::proto gRPC::grpc++ LABELS fast)
