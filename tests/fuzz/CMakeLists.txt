# Every fuzz harness of this folder replays its corpus (corpus/<folder>) as an ordinary test,
# built with the normal compiler and replay_main.cc instead of libFuzzer (zstd's regression
# driver does the same): what scripts/fuzz.sh found stays fixed. A new harness is one line.
#   fadelink_fuzz_corpus(<harness: <name>_fuzz.cc> <corpus folder> <layer label> <libraries...>)
function(fadelink_fuzz_corpus harness corpus layer)
  set(exe fadelink_${harness}_fuzz_replay)
  add_executable(${exe} ${harness}_fuzz.cc replay_main.cc)
  # The codec's harnesses use its internal headers (checksum, wire layout).
  target_include_directories(${exe} PRIVATE ${PROJECT_SOURCE_DIR}/codec/src)
  target_link_libraries(${exe} PRIVATE ${ARGN} fadelink::options)
  add_test(NAME ${layer}:fuzz_corpus_${corpus}
    COMMAND ${exe} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${corpus})
  set_tests_properties(${layer}:fuzz_corpus_${corpus} PROPERTIES LABELS "${layer};fuzz"
    ENVIRONMENT_MODIFICATION "${fadelink_lsan_on}")
endfunction()

fadelink_fuzz_corpus(codec_decoder codec codec fadelink::codec)
fadelink_fuzz_corpus(object_list objects codec fadelink::codec)
fadelink_fuzz_corpus(point_cloud points codec fadelink::codec)
fadelink_fuzz_corpus(pcd pcd agents fadelink::agents)
fadelink_fuzz_corpus(yaml yaml agents fadelink::agents)
fadelink_fuzz_corpus(cli_number cli_number cli CLI11::CLI11)
target_include_directories(fadelink_cli_number_fuzz_replay PRIVATE ${PROJECT_SOURCE_DIR}/bench/cli)
