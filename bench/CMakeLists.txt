add_compile_options(${FADELINK_DRIVER_COMPILE_OPTIONS})  # -O1 under the sanitizers
# The fadelink CLI sits at the top of the layer stack: it registers the agents' commands, the
# codec tools and every benchmark suite. It is the one target that links CLI11; cli/ holds its
# main and the commands' parsing and printing.
add_executable(fadelink
  cli/main.cc
  cli/agent_commands.cc
  cli/codec_commands.cc
  cli/dataset_commands.cc
  src/core_bench.cc
  src/security_bench.cc
  src/codec_bench.cc
  src/transport_bench.cc
  src/bare_dds_endpoint.cc
  src/model_bench.cc
  src/detection_bench.cc
  src/bandwidth_bench.cc
  src/all_bench.cc
  src/all_peer.cc
  src/all_plots.cc
  src/all_report.cc
)
target_include_directories(fadelink PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR}/cli)
target_link_libraries(fadelink PRIVATE fadelink::core fadelink::model fadelink::options CLI11::CLI11
  nlohmann_json::nlohmann_json)
# bench codec and the codec commands (encode, decode, inspect, fit).
target_link_libraries(fadelink PRIVATE fadelink::agents fadelink::codec)
install(TARGETS fadelink RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# bench all / bench bandwidth: codec messages, the agents' scene, the transport's on-air count,
# and the Python peer and plot scripts (used by path: installed copy first, else the source tree).
target_link_libraries(fadelink PRIVATE fadelink::codec fadelink::transport)
set(FADELINK_BENCH_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_FULL_DATADIR}/fadelink/python")
target_compile_definitions(fadelink PRIVATE
  FADELINK_BENCH_PYTHON_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/python"
  FADELINK_BENCH_PYTHON_INSTALL_DIR="${FADELINK_BENCH_PYTHON_INSTALL_DIR}")
install(PROGRAMS python/codec_peer.py python/plot_report.py DESTINATION ${CMAKE_INSTALL_DATADIR}/fadelink/python)
# bench model: the PyTorch peer and the reference modules it imports (training/fadelead).
install(PROGRAMS python/model_peer.py DESTINATION ${CMAKE_INSTALL_DATADIR}/fadelink/python)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/training/fadelead
  DESTINATION ${CMAKE_INSTALL_DATADIR}/fadelink/python FILES_MATCHING PATTERN "*.py"
  PATTERN "__pycache__" EXCLUDE)
# bench security: the generated DDS types and the identity script (scripts/make-security.sh).
target_link_libraries(fadelink PRIVATE fadelink::transport fadelink::idl)
target_compile_definitions(fadelink PRIVATE FADELINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
