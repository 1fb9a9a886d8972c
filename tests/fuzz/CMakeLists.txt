# libFuzzer targets (built only with -DCVBAR_FUZZ=ON; run by scripts/fuzz).
# Each <name>.cc defines LLVMFuzzerTestOneInput and becomes bin/<name>; its
# seed corpus is corpus/<name>/, written by make_corpus.py.
add_library(cvbar_fuzz_headers INTERFACE)
cvbar_include_surface(cvbar_fuzz_headers tests SCOPE INTERFACE)

function(cvbar_add_fuzzer NAME)
  cmake_parse_arguments(ARG "" "" "LINK_LIBS" ${ARGN})
  cvbar_add_executable(${NAME} SRCS ${NAME}.cc LINK_LIBS cvbar_fuzz_headers ${ARG_LINK_LIBS})
  target_link_options(${NAME} PRIVATE -fsanitize=fuzzer)
endfunction()

cvbar_add_fuzzer(fuzz_frame_decoder LINK_LIBS cvbar_proto)
cvbar_add_fuzzer(fuzz_request_handler LINK_LIBS cvbar_net cvbar_poseclient cvbar_proto)
cvbar_add_fuzzer(fuzz_client_decoder LINK_LIBS cvbar_poseclient cvbar_proto)
cvbar_add_fuzzer(fuzz_udp_datagram LINK_LIBS cvbar_proto)
cvbar_add_fuzzer(fuzz_brick_store LINK_LIBS cvbar_brick_store cvbar_proto)
cvbar_add_fuzzer(fuzz_console_request LINK_LIBS cvbar_console_http cvbar_proto)
