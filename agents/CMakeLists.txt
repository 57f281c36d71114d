fadelink_add_layer(agents STATIC
  src/codec_commands.cc
  src/scene.cc
  src/lidar.cc
  src/bev_encoder.cc
  src/bev_compressor.cc
  src/detector.cc
  src/ground_truth.cc
  src/image.cc
  src/feature_source.cc
  src/sharing.cc
  src/inbox.cc
  src/agent.cc
  src/demo.cc
  src/inject.cc
  src/commands.cc
)
target_link_libraries(fadelink_agents
  PUBLIC fadelink::core fadelink::model fadelink::codec fadelink::transport CLI11::CLI11
  PRIVATE nlohmann_json::nlohmann_json PNG::PNG Threads::Threads)
