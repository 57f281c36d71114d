# The fadelink CLI sits at the top of the layer stack: it registers the agents' commands and
# every benchmark suite.
add_executable(fadelink
  src/fadelink_main.cc
  src/core_bench.cc
)
target_include_directories(fadelink PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fadelink PRIVATE fadelink::core fadelink::options CLI11::CLI11
  nlohmann_json::nlohmann_json)
install(TARGETS fadelink RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
