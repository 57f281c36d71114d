#include "fadelink/agents/pipeline/feature_source.h"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>

#include "fadelink/core/npy.h"
#include "fadelink/core/safetensors.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("fadelink_features_" + std::to_string(getpid()));
  TempDir() { fs::create_directories(path / "agent_0"); }
  ~TempDir() { fs::remove_all(path); }
};

TEST_CASE("feature files stream maps and poses in name order", "[agents][features]") {
  TempDir dir;
  const core::BevGrid g = core::BevGrid::Opv2v();
  const int c = 8, h = g.height(), w = g.width();
  std::vector<float> features(static_cast<size_t>(c) * h * w, 0.0f), pose(16, 0.0f);
  features[5] = 3.0f;                               // channel 0, cell 5
  features[static_cast<size_t>(h) * w + 5] = 4.0f;  // channel 1, cell 5: norm 5 there
  features[7] = 1.0f;
  for (int i = 0; i < 4; ++i) pose[i * 5] = 1.0f;
  pose[3] = 12.5f;
  core::SafetensorsWriter writer;
  REQUIRE(writer.AddFloat("features", {c, h, w}, features).ok());
  REQUIRE(writer.AddFloat("pose", {4, 4}, pose).ok());
  REQUIRE(writer.Write((dir.path / "agent_0" / "000.safetensors").string()).ok());
  pose[3] = -4.0f;
  REQUIRE(core::WriteNpy((dir.path / "agent_0" / "001.features.npy").string(), {c, h, w},
                         features.data())
              .ok());
  REQUIRE(
      core::WriteNpy((dir.path / "agent_0" / "001.pose.npy").string(), {4, 4}, pose.data()).ok());
  std::vector<float> density(static_cast<size_t>(h) * w, 2.0f);
  REQUIRE(
      core::WriteNpy((dir.path / "agent_0" / "001.density.npy").string(), {h, w}, density.data())
          .ok());

  auto src = FeatureSource::Open(dir.path.string(), 0, g);
  REQUIRE(src.ok());
  CHECK(src->frames() == 2);
  BevFrame frame;
  Eigen::Matrix4d p;
  bool has_conf = true;
  REQUIRE(src->Load(0, &frame, &p, &has_conf).ok());
  CHECK_FALSE(has_conf);
  CHECK(frame.features.shape() == core::Shape3{c, h, w});
  CHECK(frame.features.data()[5] == 3.0f);
  CHECK(p(0, 3) == 12.5);
  CHECK(frame.density.data()[0] == 0.0f);
  REQUIRE(src->Load(3, &frame, &p, &has_conf).ok());  // wraps to the second file
  CHECK(p(0, 3) == -4.0);
  CHECK(frame.density.data()[100] == 2.0f);
  core::Tensor conf;
  NormConfidence(frame.features, &conf);
  CHECK(conf.data()[5] == Approx(1.0));
  CHECK(conf.data()[7] == Approx(0.2));
  CHECK(conf.data()[6] == 0.0f);
}

TEST_CASE("feature files with the wrong grid or no files are refused", "[agents][features]") {
  TempDir dir;
  const core::BevGrid g = core::BevGrid::Opv2v();
  CHECK(FeatureSource::Open(dir.path.string(), 0, g).status().code() == StatusCode::kNotFound);
  CHECK(FeatureSource::Open(dir.path.string(), 3, g).status().code() == StatusCode::kNotFound);
  std::vector<float> small(4 * 10 * 10, 1.0f), pose(16, 0.0f);
  core::SafetensorsWriter writer;
  REQUIRE(writer.AddFloat("features", {4, 10, 10}, small).ok());
  REQUIRE(writer.AddFloat("pose", {4, 4}, pose).ok());
  REQUIRE(writer.Write((dir.path / "agent_0" / "a.safetensors").string()).ok());
  auto src = FeatureSource::Open(dir.path.string(), 0, g);
  REQUIRE(src.ok());
  BevFrame frame;
  Eigen::Matrix4d p;
  bool has_conf;
  CHECK(src->Load(0, &frame, &p, &has_conf).code() == StatusCode::kShapeMismatch);
}

}  // namespace
}  // namespace fadelink::agents
