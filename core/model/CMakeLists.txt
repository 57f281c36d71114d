fadelink_add_layer(model SHARED
  src/weights.cc
  src/backbone.cc
  src/compressor.cc
  src/confidence.cc
  src/fca.cc
  src/fusion.cc
  src/detection.cc
  src/evaluation.cc
  src/learned_model.cc
)
target_link_libraries(fadelink_model PUBLIC fadelink::core PRIVATE nlohmann_json::nlohmann_json)
