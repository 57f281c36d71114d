# The fadelink CLI sits at the top of the layer stack: it registers the agents' commands and
# every benchmark suite.
add_executable(fadelink
  src/fadelink_main.cc
  src/core_bench.cc
  src/security_bench.cc
  src/codec_bench.cc
  src/transport_bench.cc
  src/model_bench.cc
  src/detection_bench.cc
  src/bandwidth_bench.cc
  src/all_bench.cc
)
target_include_directories(fadelink PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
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
# bench model: the PyTorch peer and the reference modules it imports.
install(PROGRAMS python/model_peer.py ${PROJECT_SOURCE_DIR}/tests/python/make_golden_model.py
  DESTINATION ${CMAKE_INSTALL_DATADIR}/fadelink/python)
# bench security: the generated DDS types and the identity script (scripts/make-security.sh).
target_link_libraries(fadelink PRIVATE fadelink::transport fadelink::idl)
target_compile_definitions(fadelink PRIVATE FADELINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
