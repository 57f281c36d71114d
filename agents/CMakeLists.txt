# One library, one room per concern (sources in src/<room>/, headers in
# include/fadelink/agents/<room>/):
#   sim         the world, the LiDAR and the ground truth
#   perception  BEV encoding, the bev16 compressor, the detector, warping into the ego frame
#   pipeline    one agent's frame loop, its inbox and what it shares
#   launcher    the demo's process supervision, garbage injection, the agent's flags
#   render      BEV images and PNG writing
#   tools       the codec's file tools (encode, decode, inspect, fit)
#   dataset     data in and out: the training export, the OPV2V format (PCD, YAML) both ways
# The command line that drives them lives in bench/cli/; this library does not link CLI11.
fadelink_add_layer(agents STATIC
  src/sim/scene.cc
  src/sim/lidar.cc
  src/sim/ground_truth.cc
  src/perception/bev_encoder.cc
  src/perception/bev_compressor.cc
  src/perception/detector.cc
  src/perception/learned_perception.cc
  src/perception/warp.cc
  src/pipeline/feature_source.cc
  src/pipeline/sharing.cc
  src/pipeline/inbox.cc
  src/pipeline/sharer.cc
  src/pipeline/feature_sharer.cc
  src/pipeline/box_sharer.cc
  src/pipeline/point_sharer.cc
  src/pipeline/agent.cc
  src/launcher/agent_flags.cc
  src/launcher/child_process.cc
  src/launcher/demo.cc
  src/launcher/inject.cc
  src/render/image.cc
  src/tools/codec_files.cc
  src/dataset/export_util.cc
  src/dataset/training_export.cc
  src/dataset/pcd.cc
  src/dataset/yaml_lite.cc
  src/dataset/opv2v_export.cc
  src/dataset/opv2v_reader.cc
  src/dataset/opv2v_source.cc
)
target_include_directories(fadelink_agents PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fadelink_agents
  PUBLIC fadelink::core fadelink::model fadelink::codec fadelink::transport
  PRIVATE nlohmann_json::nlohmann_json PNG::PNG Threads::Threads OpenSSL::Crypto)
