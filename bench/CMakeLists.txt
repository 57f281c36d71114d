# The fadelink CLI sits at the top of the layer stack: it registers the agents' commands and
# every benchmark suite.
add_executable(fadelink
  src/fadelink_main.cc
  src/core_bench.cc
  src/security_bench.cc
  src/codec_bench.cc
  src/transport_bench.cc
  src/model_bench.cc
)
target_include_directories(fadelink PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fadelink PRIVATE fadelink::core fadelink::options CLI11::CLI11
  nlohmann_json::nlohmann_json)
# bench codec and the codec commands (encode, decode, inspect, fit).
target_link_libraries(fadelink PRIVATE fadelink::agents fadelink::codec)
install(TARGETS fadelink RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# bench model: the PyTorch peer and the reference modules it imports.
install(PROGRAMS python/model_peer.py ${PROJECT_SOURCE_DIR}/tests/python/make_golden_model.py
  DESTINATION ${CMAKE_INSTALL_DATADIR}/fadelink/python)
# bench security: the generated DDS types and the identity script (scripts/make-security.sh).
target_link_libraries(fadelink PRIVATE fadelink::transport fadelink::idl)
target_compile_definitions(fadelink PRIVATE FADELINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
