#include "fadelink/agents/tools/codec_files.h"

#include <catch2/catch.hpp>
#include <filesystem>

#include "fadelink/core/npy.h"
#include "fadelink/core/safetensors.h"

namespace fadelink::agents {
namespace {

TEST_CASE("GridFor picks the preset whose shape matches, else a centred 1.6 m grid", "[agents]") {
  auto g = GridFor("auto", 48, 176);
  REQUIRE(g.ok());
  CHECK(*g == core::BevGrid::Opv2v());
  g = GridFor("auto", 50, 126);
  REQUIRE(g.ok());
  CHECK(*g == core::BevGrid::DairV2x());
  g = GridFor("auto", 10, 20);
  REQUIRE(g.ok());
  CHECK(g->height() == 10);
  CHECK(g->width() == 20);
  CHECK(g->x_min == Approx(-16.0f));
  CHECK(GridFor("dair", 1, 1)->width() == 126);
  CHECK(GridFor("mars", 1, 1).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("ReadFeatureFile reads .npy and named .safetensors tensors", "[agents]") {
  const auto dir = std::filesystem::temp_directory_path() / "fadelink_codec_commands_test";
  std::filesystem::create_directories(dir);
  core::Tensor t(2, 3, 4);
  for (int64_t i = 0; i < t.size(); ++i) t.data()[i] = 0.5f * i;
  const std::string npy = (dir / "f.npy").string();
  REQUIRE(core::WriteNpy(npy, t).ok());
  auto back = ReadFeatureFile(npy);
  REQUIRE(back.ok());
  CHECK(back->shape() == t.shape());
  CHECK(back->data()[23] == 11.5f);

  core::SafetensorsWriter w;
  REQUIRE(w.AddFloat("features", {2, 3, 4}, std::span<const float>(t.data(), 24)).ok());
  REQUIRE(w.AddFloat("other", {1}, std::span<const float>(t.data(), 1)).ok());
  const std::string st = (dir / "f.safetensors").string();
  REQUIRE(w.Write(st).ok());
  auto named = ReadFeatureFile(st + ":features");
  REQUIRE(named.ok());
  CHECK(named->data()[5] == 2.5f);
  CHECK(ReadFeatureFile(st).status().code() == StatusCode::kInvalidArgument);  // ambiguous
  CHECK(ReadFeatureFile(st + ":missing").status().code() == StatusCode::kNotFound);
  CHECK(ReadFeatureFile((dir / "f.txt").string()).status().code() == StatusCode::kInvalidArgument);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fadelink::agents
