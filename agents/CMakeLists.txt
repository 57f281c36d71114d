add_library(fadelink_agents STATIC
  src/codec_commands.cc
  src/scene.cc
  src/lidar.cc
  src/bev_encoder.cc
  src/detector.cc
  src/ground_truth.cc
  src/image.cc
  src/feature_source.cc
  src/agent.cc
  src/demo.cc
  src/commands.cc
)
add_library(fadelink::agents ALIAS fadelink_agents)
target_include_directories(fadelink_agents PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(fadelink_agents
  PUBLIC fadelink::core fadelink::codec fadelink::transport CLI11::CLI11
  PRIVATE fadelink::options nlohmann_json::nlohmann_json PNG::PNG Threads::Threads)
