add_library(fadelink_agents STATIC
  src/scene.cc
  src/lidar.cc
  src/bev_encoder.cc
  src/detector.cc
  src/ground_truth.cc
)
add_library(fadelink::agents ALIAS fadelink_agents)
target_include_directories(fadelink_agents PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(fadelink_agents
  PUBLIC fadelink::core
  PRIVATE fadelink::options nlohmann_json::nlohmann_json PNG::PNG Threads::Threads)
