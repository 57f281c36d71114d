#include "fadelink/agents/pipeline/agent.h"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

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
  c.features_dir.clear();
  c.model_dir = "models/fadelead";
  c.policy = codec::Policy::kCbp;
  CHECK_FALSE(NeedsBevContext(c));  // a trained model reads the 64 geometric channels
}

TEST_CASE("a model folder that does not load is refused with what is wrong", "[agents][agent]") {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::temp_directory_path() / ("fadelink_bad_model_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  AgentConfig c;
  c.model_dir = dir.string();
  c.output_dir.clear();
  Status s = RunAgent(c, nullptr, nullptr);  // no files at all
  CHECK(s.code() != StatusCode::kOk);
  CHECK(s.message().find(dir.string()) != std::string::npos);
  std::ofstream(dir / "config.json") << "{\"config\": {\"variant\": \"fadelead\"}}";
  s = RunAgent(c, nullptr, nullptr);  // a config without most keys, no weights
  CHECK(s.code() != StatusCode::kOk);
  CHECK(s.message().find("config.json") != std::string::npos);
  c.weights_path = "weights.safetensors";  // --model brings its own modules
  s = RunAgent(c, nullptr, nullptr);
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.message().find("--model") != std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace fadelink::agents
