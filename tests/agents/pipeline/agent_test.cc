#include "fadelink/agents/pipeline/agent.h"

#include <catch2/catch.hpp>

namespace fadelink::agents {
namespace {

TEST_CASE("the BEV context is computed only where something reads it", "[agents][agent]") {
  AgentConfig c;
  CHECK_FALSE(NeedsBevContext(c));  // the demo: bev16, FadeLead, heuristic detector
  c.share = ShareMode::kLate;
  CHECK_FALSE(NeedsBevContext(c));
  c.policy = codec::Policy::kCbp;
  CHECK_FALSE(NeedsBevContext(c));  // CBP is not used when boxes are shared
  c.share = ShareMode::kIntermediate;
  CHECK(NeedsBevContext(c));
  c = AgentConfig{};
  c.compressor_path = kBuiltinCompressor;
  CHECK_FALSE(NeedsBevContext(c));
  c.compressor_path = kNoCompressor;
  CHECK(NeedsBevContext(c));  // the message carries all 256 channels
  c.compressor_path = "pca.safetensors";
  CHECK(NeedsBevContext(c));
  c = AgentConfig{};
  c.weights_path = "model.safetensors";
  CHECK(NeedsBevContext(c));
  c = AgentConfig{};
  c.features_dir = "maps";
  CHECK(NeedsBevContext(c));
}

}  // namespace
}  // namespace fadelink::agents
