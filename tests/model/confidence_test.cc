#include "fadelink/model/confidence.h"

#include <catch2/catch.hpp>

#include "model_golden.h"

namespace fadelink::model {
namespace {

using core::testing::kGoldenTolerance;
using core::testing::MaxRelativeError;
using core::testing::OpenGolden;
using core::testing::ReadGolden;

TEST_CASE("ConfidenceGenerator matches PyTorch, raw and smoothed", "[model]") {
  auto file = OpenGolden("confidence.safetensors");
  auto raw = ConfidenceGenerator::Load(*file);
  REQUIRE(raw.ok());
  CHECK(raw->channels() == 32);
  CHECK(raw->anchors() == 2);
  const core::Tensor features = ReadGolden(*file, "input.features");
  core::Tensor conf;
  REQUIRE(raw->Run(features, &conf).ok());
  const core::Tensor want = ReadGolden(*file, "output.confidence");
  CHECK(MaxRelativeError(conf, want) <= kGoldenTolerance);

  auto smooth = ConfidenceGenerator::Load(*file, "", {.smooth = true});
  REQUIRE(smooth.ok());
  core::Tensor smoothed;
  REQUIRE(smooth->Run(features, &smoothed).ok());
  CHECK(MaxRelativeError(smoothed, ReadGolden(*file, "output.smoothed")) <= kGoldenTolerance);
}

TEST_CASE("ConfidenceGenerator golden comparison detects a perturbed weight", "[model]") {
  const std::vector<uint8_t> bytes =
      core::testing::PerturbedCopy("confidence.safetensors", "conv.weight", 5, 1.1f);
  auto file = core::SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  auto gen = ConfidenceGenerator::Load(**file);
  REQUIRE(gen.ok());
  core::Tensor conf;
  REQUIRE(gen->Run(ReadGolden(**file, "input.features"), &conf).ok());
  const double err = MaxRelativeError(conf, ReadGolden(**file, "output.confidence"));
  CAPTURE(err);
  CHECK(err > kGoldenTolerance);
}

TEST_CASE("ConfidenceGenerator rejects bad inputs with specific codes", "[model]") {
  auto file = OpenGolden("confidence.safetensors");
  auto missing = ConfidenceGenerator::Load(*file, "generator.");
  REQUIRE_FALSE(missing.ok());
  CHECK(missing.status().code() == StatusCode::kNotFound);
  CHECK_THAT(missing.status().message(), Catch::Contains("generator.conv.weight"));
  auto bad_kernel = ConfidenceGenerator::Load(*file, "", {.smooth = true, .kernel_size = 4});
  REQUIRE_FALSE(bad_kernel.ok());
  CHECK(bad_kernel.status().code() == StatusCode::kInvalidArgument);
  auto gen = ConfidenceGenerator::Load(*file);
  REQUIRE(gen.ok());
  core::Tensor wrong(16, 12, 20), conf;
  CHECK(gen->Run(wrong, &conf).code() == StatusCode::kShapeMismatch);
}

}  // namespace
}  // namespace fadelink::model
