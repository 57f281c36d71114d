find_package(Catch2 2 REQUIRED)
add_compile_options(${FADELINK_DRIVER_COMPILE_OPTIONS})  # -O1 under the sanitizers
include(Catch)

# One test executable per layer; each test case is registered with CTest by catch_discover_tests.

# Sanitizer options per test (presets ci and debug): LeakSanitizer on, except where a test's
# processes create Fast DDS participants (tag [dds] in the Catch2 executables that mix both):
# Fast DDS 2.9 keeps process-lifetime allocations and trips new_delete_type_mismatch when a
# participant is deleted. Every test sets one of the two.
set(fadelink_lsan_on "ASAN_OPTIONS=set:detect_leaks=1:abort_on_error=1")
set(fadelink_lsan_off "ASAN_OPTIONS=set:detect_leaks=0:abort_on_error=1:new_delete_type_mismatch=0")
# A Catch2 test that cannot run WARNs "FADELINK_SKIP: <why>" and returns: ctest says Skipped.
set(fadelink_skip SKIP_REGULAR_EXPRESSION "FADELINK_SKIP:")
add_executable(fadelink_core_tests
  core/status_test.cc
  core/bev_grid_test.cc
  core/pose_test.cc
  core/safetensors_test.cc
  core/npy_test.cc
  core/file_io_test.cc
  core/half_test.cc
  core/tensor_test.cc
  core/ops_test.cc
  core/sparse_map_test.cc
  core/box_test.cc
  core/channel_compressor_test.cc
  core/ops_parity_test.cc
)
target_link_libraries(fadelink_core_tests PRIVATE fadelink::core fadelink::options Catch2::Catch2WithMain)
target_compile_definitions(fadelink_core_tests PRIVATE
  FADELINK_TESTDATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/testdata")
catch_discover_tests(fadelink_core_tests TEST_PREFIX "core:" PROPERTIES LABELS core
  ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})


# The model runtime (fadelink::model): golden tests against the PyTorch reference modules
# (tests/python/make_golden_model.py, tests/testdata/model).
add_executable(fadelink_model_tests
  model/confidence_test.cc
  model/fca_test.cc
  model/fusion_test.cc
  model/detection_test.cc
  model/evaluation_test.cc
  model/compressor_test.cc
  model/backbone_test.cc
  model/learned_model_test.cc
)
target_include_directories(fadelink_model_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(fadelink_model_tests PRIVATE fadelink::model fadelink::options
  nlohmann_json::nlohmann_json Catch2::Catch2WithMain)
target_compile_definitions(fadelink_model_tests PRIVATE
  FADELINK_TESTDATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/testdata"
  FADELINK_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
catch_discover_tests(fadelink_model_tests TEST_PREFIX "model:" PROPERTIES LABELS model
  ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})
# Replaces the global allocator to count allocations, so it runs in its own executable.
add_executable(fadelink_model_alloc_tests model/learned_alloc_test.cc)
target_include_directories(fadelink_model_alloc_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(fadelink_model_alloc_tests PRIVATE fadelink::model fadelink::options Catch2::Catch2WithMain)
target_compile_definitions(fadelink_model_alloc_tests PRIVATE
  FADELINK_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
catch_discover_tests(fadelink_model_alloc_tests TEST_PREFIX "model:" PROPERTIES LABELS model
  ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})

# Codec tests include the codec's internal headers (index coding, quantisation) directly.
add_executable(fadelink_codec_tests
  codec/selection_test.cc
  codec/index_coding_test.cc
  codec/quantize_test.cc
  codec/encoder_test.cc
  codec/decoder_test.cc
  codec/rate_control_test.cc
  codec/golden_test.cc
  codec/mutation_test.cc
  codec/payload_test.cc
  codec/object_list_test.cc
  codec/point_cloud_test.cc
)
target_include_directories(fadelink_codec_tests PRIVATE ${PROJECT_SOURCE_DIR}/codec/src)
target_link_libraries(fadelink_codec_tests PRIVATE fadelink::codec fadelink::model fadelink::options
  nlohmann_json::nlohmann_json Catch2::Catch2WithMain)
target_compile_definitions(fadelink_codec_tests PRIVATE
  FADELINK_TESTDATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/testdata")
catch_discover_tests(fadelink_codec_tests TEST_PREFIX "codec:" PROPERTIES LABELS codec
  ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})
# Regenerates tests/testdata/codec (golden messages for a new format version); not a test.
add_executable(fadelink_codec_make_golden codec/make_golden.cc)
target_include_directories(fadelink_codec_make_golden PRIVATE ${PROJECT_SOURCE_DIR}/codec/src)
target_link_libraries(fadelink_codec_make_golden PRIVATE fadelink::codec fadelink::model fadelink::options
  nlohmann_json::nlohmann_json)
# Replaces the global allocator to count allocations, so it runs in its own executable.
add_executable(fadelink_codec_alloc_tests codec/alloc_test.cc)
target_include_directories(fadelink_codec_alloc_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/core
  ${PROJECT_SOURCE_DIR}/codec/src)
target_link_libraries(fadelink_codec_alloc_tests PRIVATE fadelink::codec fadelink::model fadelink::options Catch2::Catch2WithMain)
catch_discover_tests(fadelink_codec_alloc_tests TEST_PREFIX "codec:" PROPERTIES LABELS codec
  ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})

add_executable(fadelink_agents_tests
  agents/sim/scene_test.cc
  agents/sim/lidar_test.cc
  agents/sim/ground_truth_test.cc
  agents/perception/bev_encoder_test.cc
  agents/perception/bev_compressor_test.cc
  agents/perception/detector_test.cc
  agents/perception/warp_test.cc
  agents/pipeline/agent_test.cc
  agents/pipeline/inbox_test.cc
  agents/pipeline/feature_source_test.cc
  agents/pipeline/sharing_test.cc
  agents/launcher/child_process_test.cc
  agents/launcher/demo_test.cc
  agents/launcher/fault_test.cc
  agents/tools/codec_files_test.cc
  agents/dataset/training_export_test.cc
  agents/dataset/pcd_test.cc
  agents/dataset/yaml_lite_test.cc
  agents/dataset/opv2v_test.cc
  # The agents' commands of bench/cli/, parsed as the fadelink executable parses them.
  bench/cli/agent_commands_test.cc
  ${PROJECT_SOURCE_DIR}/bench/cli/agent_commands.cc
)
# tests/agents for the shared test helpers; agents/src for the internal noise seeds (sim/random.h)
# that the training export test re-runs the LiDAR with.
target_include_directories(fadelink_agents_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/agents
  ${PROJECT_SOURCE_DIR}/bench/cli ${PROJECT_SOURCE_DIR}/agents/src)
target_link_libraries(fadelink_agents_tests PRIVATE fadelink::agents fadelink::options CLI11::CLI11
  nlohmann_json::nlohmann_json Catch2::Catch2WithMain)
# The agents' CLI alone, started as child processes by the demo tests.
add_executable(fadelink_agent_runner bench/cli/agent_runner_main.cc
  ${PROJECT_SOURCE_DIR}/bench/cli/agent_commands.cc)
target_include_directories(fadelink_agent_runner PRIVATE ${PROJECT_SOURCE_DIR}/bench/cli)
target_link_libraries(fadelink_agent_runner PRIVATE fadelink::agents fadelink::options CLI11::CLI11)
target_compile_definitions(fadelink_agents_tests PRIVATE
  FADELINK_AGENT_RUNNER="$<TARGET_FILE:fadelink_agent_runner>"
  FADELINK_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
add_dependencies(fadelink_agents_tests fadelink_agent_runner)
# Serial: the demo tests run several agent processes against real time.
catch_discover_tests(fadelink_agents_tests TEST_SPEC "~[dds]" TEST_PREFIX "agents:"
  PROPERTIES LABELS agents RUN_SERIAL TRUE ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})
catch_discover_tests(fadelink_agents_tests TEST_SPEC "[dds]" TEST_PREFIX "agents:"
  PROPERTIES LABELS agents RUN_SERIAL TRUE ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})

add_subdirectory(fuzz)

# Transport: unit tests plus multi-process tests that spawn fadelink_transport_peer.
add_executable(fadelink_transport_peer transport/peer_main.cc)
target_link_libraries(fadelink_transport_peer PRIVATE fadelink::transport fadelink::idl fadelink::options
  CLI11::CLI11 nlohmann_json::nlohmann_json)
add_executable(fadelink_transport_tests
  transport/link_model_test.cc
  transport/budget_test.cc
  transport/stats_test.cc
  transport/participant_test.cc
  transport/neighbour_table_test.cc
  transport/delivery_queue_test.cc
  transport/qos_test.cc
  transport/dds_qos_test.cc
  transport/idl_conversion_test.cc
  transport/sequence_guard_test.cc
)
target_link_libraries(fadelink_transport_tests PRIVATE fadelink::transport fadelink::idl fadelink::options
  nlohmann_json::nlohmann_json Catch2::Catch2WithMain)
# idl_conversion_test reaches the transport's private IDL header (it names generated types).
target_include_directories(fadelink_transport_tests PRIVATE ${PROJECT_SOURCE_DIR}/transport/src)
target_compile_definitions(fadelink_transport_tests PRIVATE
  FADELINK_TRANSPORT_PEER="$<TARGET_FILE:fadelink_transport_peer>")
add_dependencies(fadelink_transport_tests fadelink_transport_peer)
catch_discover_tests(fadelink_transport_tests TEST_SPEC "~[dds]" TEST_PREFIX "transport:"
  PROPERTIES LABELS transport ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})
catch_discover_tests(fadelink_transport_tests TEST_SPEC "[dds]" TEST_PREFIX "transport:"
  PROPERTIES LABELS transport ENVIRONMENT_MODIFICATION ${fadelink_lsan_off} ${fadelink_skip})
# The on-air byte count against a packet capture (capture_check.sh): two peers (each datagram
# carries INFO_DST), three (each writer's datagram goes without it to two readers), behind the
# flow controller (35,000 B datagrams) and without it. The 150 kB message is over a third's share.
function(fadelink_capture_test name)
  add_test(NAME transport:capture_${name}
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/transport/capture_check.sh ${CMAKE_BINARY_DIR} ${ARGN})
  set_tests_properties(transport:capture_${name} PROPERTIES LABELS transport TIMEOUT 240
    RUN_SERIAL TRUE SKIP_RETURN_CODE 77 ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})
endfunction()
fadelink_capture_test(2_peers 2 3001 150000)
fadelink_capture_test(3_peers 3 3001 100000)
fadelink_capture_test(3_peers_no_flow_controller 3 3001 100000 --no-flow-controller)

# DDS-Security: secured participants on 127.0.0.1; links fadelink::idl for the BEV and status
# types. The identities (scripts/make-security.sh, openssl) are made once by a fixture.
add_executable(fadelink_security_tests transport/security_test.cc)
target_link_libraries(fadelink_security_tests PRIVATE fadelink::transport fadelink::idl
  fadelink::options Catch2::Catch2WithMain)
target_compile_definitions(fadelink_security_tests PRIVATE FADELINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set(fadelink_security_pki "${CMAKE_CURRENT_BINARY_DIR}/security-pki")
add_test(NAME security:make-pki COMMAND ${CMAKE_COMMAND} -E env
  FADELINK_SECURITY_PKI=${fadelink_security_pki} $<TARGET_FILE:fadelink_security_tests> "[.make-pki]")
add_test(NAME security:remove-pki COMMAND ${CMAKE_COMMAND} -E rm -rf ${fadelink_security_pki})
set_tests_properties(security:make-pki PROPERTIES FIXTURES_SETUP fadelink_security_pki
  LABELS security TIMEOUT 120 ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})
set_tests_properties(security:remove-pki PROPERTIES FIXTURES_CLEANUP fadelink_security_pki
  LABELS security)
catch_discover_tests(fadelink_security_tests TEST_PREFIX "security:"
  PROPERTIES LABELS security RESOURCE_LOCK fadelink_security TIMEOUT 120
  FIXTURES_REQUIRED fadelink_security_pki ENVIRONMENT FADELINK_SECURITY_PKI=${fadelink_security_pki}
  ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})

# bench all --quick end to end (tests/bench/all_bench_smoke.cmake): results.jsonl and report.md
# exist and carry the bandwidth relation table. Serial: its suites start DDS participants and
# time things, and its budget assumes the machine is not running other tests.
if(TARGET fadelink)
  add_test(NAME bench:all_quick
    COMMAND ${CMAKE_COMMAND} -DFADELINK=$<TARGET_FILE:fadelink>
            -DOUT=${CMAKE_CURRENT_BINARY_DIR}/bench_all_quick -DBUDGET=75
            -P ${CMAKE_CURRENT_SOURCE_DIR}/bench/all_bench_smoke.cmake)
  set_tests_properties(bench:all_quick PROPERTIES LABELS bench TIMEOUT 150 RUN_SERIAL TRUE
    ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})
  # A suite that crashes (the hidden --testing-crash) or overruns fails the run: exit 1, verdict.
  add_test(NAME bench:all_crashed_suite
    COMMAND ${CMAKE_COMMAND} -DFADELINK=$<TARGET_FILE:fadelink>
            -DOUT=${CMAKE_CURRENT_BINARY_DIR}/bench_all_crashed "-DFAILING=FAILED.*bandwidth failed .killed by signal 6"
            "-DARGS=--quick --only bandwidth --testing-crash bandwidth --no-peer --no-plots"
            -P ${CMAKE_CURRENT_SOURCE_DIR}/bench/all_bench_smoke.cmake)
  add_test(NAME bench:all_suite_timeout
    COMMAND ${CMAKE_COMMAND} -DFADELINK=$<TARGET_FILE:fadelink>
            -DOUT=${CMAKE_CURRENT_BINARY_DIR}/bench_all_timeout "-DFAILING=FAILED.*core timeout .stopped after 1 s"
            "-DARGS=--only core --suite-timeout 1 --no-peer --no-plots"
            -P ${CMAKE_CURRENT_SOURCE_DIR}/bench/all_bench_smoke.cmake)
  set_tests_properties(bench:all_crashed_suite bench:all_suite_timeout PROPERTIES LABELS bench
    TIMEOUT 60 ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})
  # The fadelink binary on bad input: numeric options, unreadable files, failed writes.
  add_executable(fadelink_cli_tests bench/cli/cli_errors_test.cc)
  target_include_directories(fadelink_cli_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/codec
    ${PROJECT_SOURCE_DIR}/codec/src)
  target_link_libraries(fadelink_cli_tests PRIVATE fadelink::codec fadelink::options
    Catch2::Catch2WithMain)
  target_compile_definitions(fadelink_cli_tests PRIVATE FADELINK_CLI="$<TARGET_FILE:fadelink>")
  add_dependencies(fadelink_cli_tests fadelink)
  # The fadelink binary links Fast DDS, whose process-lifetime allocations LeakSanitizer would report.
  catch_discover_tests(fadelink_cli_tests TEST_PREFIX "cli:" PROPERTIES LABELS cli TIMEOUT 300
    ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})
endif()

# training/tests: Python unittest of the training code (safetensors, the export reader, the model
# and its tensor contract, a smoke training run, the golden files byte-identical). They need
# Debian's python3-torch: where /usr/bin/python3 does not import it they report as skipped.
set(fadelink_need_torch sh ${CMAKE_CURRENT_SOURCE_DIR}/python/if_torch.sh)
add_test(NAME training:python
  COMMAND ${fadelink_need_torch} /usr/bin/python3 -m unittest discover -s training/tests -t .
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(training:python PROPERTIES LABELS training TIMEOUT 180 SKIP_RETURN_CODE 77
  ENVIRONMENT "OMP_NUM_THREADS=1;OPENBLAS_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
# scripts/train.sh --smoke: a tiny export by this build's fadelink, every variant a few steps
# (the loss falls, each run's test AP is evaluated), the model cards written.
if(TARGET fadelink)
  add_test(NAME training:smoke
    COMMAND ${fadelink_need_torch} ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1
      bash ${PROJECT_SOURCE_DIR}/scripts/train.sh --smoke --threads 1
        --work ${CMAKE_CURRENT_BINARY_DIR}/training_smoke --fadelink $<TARGET_FILE:fadelink>)
  # LeakSanitizer off: the export runs the fadelink executable, which carries Fast DDS.
  set_tests_properties(training:smoke PROPERTIES LABELS training TIMEOUT 600 SKIP_RETURN_CODE 77
    FIXTURES_SETUP training_smoke_run ENVIRONMENT_MODIFICATION ${fadelink_lsan_off})
  # The smoke run's seven exported models load in the C++ runtime and run a frame.
  add_test(NAME training:smoke_models_load
    COMMAND ${fadelink_need_torch} $<TARGET_FILE:fadelink_model_tests>
      "every trained model folder loads and runs one frame")
  set_tests_properties(training:smoke_models_load PROPERTIES LABELS training SKIP_RETURN_CODE 77
    FIXTURES_REQUIRED training_smoke_run
    ENVIRONMENT "FADELINK_LEARNED_DIRS=${CMAKE_CURRENT_BINARY_DIR}/training_smoke/runs"
    ENVIRONMENT_MODIFICATION ${fadelink_lsan_on})
endif()

# clang-format-14 over the tracked sources (scripts/check-format.sh). A test rather than a step
# of scripts/run-tests.sh: it is reported with the others and does not stop the run.
add_test(NAME format:clang-format COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check-format.sh)
set_tests_properties(format:clang-format PROPERTIES LABELS format SKIP_RETURN_CODE 77 TIMEOUT 120)
