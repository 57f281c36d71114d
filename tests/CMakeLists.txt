find_package(Catch2 2 REQUIRED)
include(Catch)

# One test executable per layer; each test case is registered with CTest by catch_discover_tests.
add_executable(fadelink_core_tests
  core/status_test.cc
  core/bev_grid_test.cc
  core/pose_test.cc
  core/safetensors_test.cc
  core/npy_test.cc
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
catch_discover_tests(fadelink_core_tests TEST_PREFIX "core:" PROPERTIES LABELS core)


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
catch_discover_tests(fadelink_model_tests TEST_PREFIX "model:" PROPERTIES LABELS model)
# Replaces the global allocator to count allocations, so it runs in its own executable.
add_executable(fadelink_model_alloc_tests model/learned_alloc_test.cc)
target_include_directories(fadelink_model_alloc_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(fadelink_model_alloc_tests PRIVATE fadelink::model fadelink::options Catch2::Catch2WithMain)
target_compile_definitions(fadelink_model_alloc_tests PRIVATE
  FADELINK_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
catch_discover_tests(fadelink_model_alloc_tests TEST_PREFIX "model:" PROPERTIES LABELS model)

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
catch_discover_tests(fadelink_codec_tests TEST_PREFIX "codec:" PROPERTIES LABELS codec)
# Regenerates tests/testdata/codec (golden messages for a new format version); not a test.
add_executable(fadelink_codec_make_golden codec/make_golden.cc)
target_include_directories(fadelink_codec_make_golden PRIVATE ${PROJECT_SOURCE_DIR}/codec/src)
target_link_libraries(fadelink_codec_make_golden PRIVATE fadelink::codec fadelink::model fadelink::options
  nlohmann_json::nlohmann_json)
# Replaces the global allocator to count allocations, so it runs in its own executable.
add_executable(fadelink_codec_alloc_tests codec/alloc_test.cc)
target_include_directories(fadelink_codec_alloc_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(fadelink_codec_alloc_tests PRIVATE fadelink::codec fadelink::model fadelink::options Catch2::Catch2WithMain)
catch_discover_tests(fadelink_codec_alloc_tests TEST_PREFIX "codec:" PROPERTIES LABELS codec)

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
catch_discover_tests(fadelink_agents_tests TEST_PREFIX "agents:" PROPERTIES LABELS agents RUN_SERIAL TRUE)

# The dataset readers' fuzz corpora (tests/fuzz/corpus/{pcd,yaml}), replayed through the libFuzzer
# harnesses with a plain main: what scripts/fuzz.sh found stays fixed.
foreach(reader pcd yaml)
  add_executable(fadelink_${reader}_fuzz_replay fuzz/${reader}_fuzz.cc fuzz/replay_main.cc)
  target_link_libraries(fadelink_${reader}_fuzz_replay PRIVATE fadelink::agents fadelink::options)
  add_test(NAME agents:fuzz_corpus_${reader}
    COMMAND fadelink_${reader}_fuzz_replay ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${reader})
  set_tests_properties(agents:fuzz_corpus_${reader} PROPERTIES LABELS agents)
endforeach()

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
catch_discover_tests(fadelink_transport_tests TEST_PREFIX "transport:" PROPERTIES LABELS transport)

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
  LABELS security TIMEOUT 120)
set_tests_properties(security:remove-pki PROPERTIES FIXTURES_CLEANUP fadelink_security_pki
  LABELS security)
catch_discover_tests(fadelink_security_tests TEST_PREFIX "security:"
  PROPERTIES LABELS security RESOURCE_LOCK fadelink_security TIMEOUT 120
  FIXTURES_REQUIRED fadelink_security_pki ENVIRONMENT FADELINK_SECURITY_PKI=${fadelink_security_pki})

# bench all --quick end to end (tests/bench/all_bench_smoke.cmake): results.jsonl and report.md
# exist and carry the bandwidth relation table. Serial: its suites start DDS participants and
# time things, and its budget assumes the machine is not running other tests.
if(TARGET fadelink)
  add_test(NAME bench:all_quick
    COMMAND ${CMAKE_COMMAND} -DFADELINK=$<TARGET_FILE:fadelink>
            -DOUT=${CMAKE_CURRENT_BINARY_DIR}/bench_all_quick -DBUDGET=75
            -P ${CMAKE_CURRENT_SOURCE_DIR}/bench/all_bench_smoke.cmake)
  set_tests_properties(bench:all_quick PROPERTIES LABELS bench TIMEOUT 150 RUN_SERIAL TRUE)
endif()

# training/tests: Python unittest of the training code (safetensors, the export reader, the model
# and its tensor contract, a smoke training run, the golden files byte-identical). Needs Debian's
# python3-torch, so it is registered only where /usr/bin/python3 imports it.
execute_process(COMMAND /usr/bin/python3 -c "import torch, numpy, matplotlib"
  RESULT_VARIABLE fadelink_python_torch OUTPUT_QUIET ERROR_QUIET)
if(fadelink_python_torch EQUAL 0)
  add_test(NAME training:python
    COMMAND /usr/bin/python3 -m unittest discover -s training/tests -t .
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(training:python PROPERTIES LABELS training TIMEOUT 180
    ENVIRONMENT "OMP_NUM_THREADS=1;OPENBLAS_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
  # scripts/train.sh --smoke: a tiny export by this build's fadelink, every variant a few steps
  # (the loss falls, each run's test AP is evaluated), the model cards written.
  add_test(NAME training:smoke
    COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1
      bash ${PROJECT_SOURCE_DIR}/scripts/train.sh --smoke --threads 1
        --work ${CMAKE_CURRENT_BINARY_DIR}/training_smoke --fadelink $<TARGET_FILE:fadelink>)
  set_tests_properties(training:smoke PROPERTIES LABELS training TIMEOUT 600
    FIXTURES_SETUP training_smoke_run)
  # The smoke run's seven exported models load in the C++ runtime and run a frame.
  add_test(NAME training:smoke_models_load
    COMMAND fadelink_model_tests "every trained model folder loads and runs one frame")
  set_tests_properties(training:smoke_models_load PROPERTIES LABELS training
    FIXTURES_REQUIRED training_smoke_run
    ENVIRONMENT "FADELINK_LEARNED_DIRS=${CMAKE_CURRENT_BINARY_DIR}/training_smoke/runs")
endif()
