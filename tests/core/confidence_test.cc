#include "fadelink/core/confidence.h"

#include <catch2/catch.hpp>

#include "model_golden.h"

namespace fadelink::core {
namespace {

using testing::kGoldenTolerance;
using testing::MaxRelativeError;
using testing::OpenGolden;
using testing::ReadGolden;

TEST_CASE("ConfidenceGenerator matches PyTorch, raw and smoothed", "[core][model]") {
  auto file = OpenGolden("confidence.safetensors");
  auto raw = ConfidenceGenerator::Load(*file);
  REQUIRE(raw.ok());
  CHECK(raw->channels() == 32);
  CHECK(raw->anchors() == 2);
  const Tensor features = ReadGolden(*file, "input.features");
  Tensor conf;
  REQUIRE(raw->Run(features, &conf).ok());
  const Tensor want = ReadGolden(*file, "output.confidence");
  CHECK(MaxRelativeError(conf, want) <= kGoldenTolerance);

  auto smooth = ConfidenceGenerator::Load(*file, "", {.smooth = true});
  REQUIRE(smooth.ok());
  Tensor smoothed;
  REQUIRE(smooth->Run(features, &smoothed).ok());
  CHECK(MaxRelativeError(smoothed, ReadGolden(*file, "output.smoothed")) <= kGoldenTolerance);
}

TEST_CASE("ConfidenceGenerator golden comparison detects a perturbed weight", "[core][model]") {
  const std::vector<uint8_t> bytes =
      testing::PerturbedCopy("confidence.safetensors", "conv.weight", 5, 1.1f);
  auto file = SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  auto gen = ConfidenceGenerator::Load(**file);
  REQUIRE(gen.ok());
  Tensor conf;
  REQUIRE(gen->Run(ReadGolden(**file, "input.features"), &conf).ok());
  const double err = MaxRelativeError(conf, ReadGolden(**file, "output.confidence"));
  CAPTURE(err);
  CHECK(err > kGoldenTolerance);
}

TEST_CASE("ConfidenceGenerator rejects bad inputs with specific codes", "[core][model]") {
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
  Tensor wrong(16, 12, 20), conf;
  CHECK(gen->Run(wrong, &conf).code() == StatusCode::kShapeMismatch);
}

TEST_CASE("Density refinement matches PyTorch", "[core][model]") {
  auto file = OpenGolden("confidence.safetensors");
  const Tensor conf = ReadGolden(*file, "output.confidence");
  const Tensor density = ReadGolden(*file, "input.density");
  Tensor refined;
  RefineConfidence(conf, density, &refined);
  CHECK(MaxRelativeError(refined, ReadGolden(*file, "output.refined")) <= kGoldenTolerance);
  // In place gives the same.
  Tensor in_place = conf;
  RefineConfidence(in_place, density, in_place.view());
  CHECK(MaxRelativeError(in_place, refined) == 0.0);
}

TEST_CASE("Density refinement: densest cell goes to zero, constant density is no prior",
          "[core][model]") {
  Tensor conf(1, 1, 3), density(1, 1, 3), out;
  conf.at(0, 0, 0) = 0.5f; conf.at(0, 0, 1) = 0.8f; conf.at(0, 0, 2) = 0.9f;
  density.at(0, 0, 0) = 2; density.at(0, 0, 1) = 6; density.at(0, 0, 2) = 10;
  RefineConfidence(conf, density, &out);
  CHECK(out.at(0, 0, 0) == Approx(0.5f));          // least dense: unchanged
  CHECK(out.at(0, 0, 1) == Approx(0.8f * 0.5f));   // halfway
  CHECK(out.at(0, 0, 2) == 0.0f);                  // densest: reliable negative
  density.SetZero();
  for (int i = 0; i < 3; ++i) density.at(0, 0, i) = 7;
  RefineConfidence(conf, density, &out);
  for (int i = 0; i < 3; ++i) CHECK(out.at(0, 0, i) == conf.at(0, 0, i));
}

}  // namespace
}  // namespace fadelink::core
