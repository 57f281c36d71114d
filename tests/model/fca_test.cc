#include "fadelink/model/fca.h"

#include <catch2/catch.hpp>
#include <random>

#include "model_golden.h"

namespace fadelink::model {
namespace {

using core::testing::kGoldenTolerance;
using core::testing::MaxRelativeError;
using core::testing::OpenGolden;
using core::testing::ReadGolden;

double GoldenError(const core::SafetensorsFile& file) {
  auto fca = Fca::Load(file, "", {.heads = 4});
  REQUIRE(fca.ok());
  core::Tensor features = ReadGolden(file, "input.features");
  const std::vector<int32_t> cells = core::testing::ReadInt32(file, "input.cells");
  REQUIRE(fca->Apply(cells, features.view()).ok());
  return MaxRelativeError(features, ReadGolden(file, "output.features"));
}

TEST_CASE("FCA matches PyTorch's MSDeformAttn reference", "[model]") {
  auto file = OpenGolden("fca.safetensors");
  auto fca = Fca::Load(*file, "", {.heads = 4});
  REQUIRE(fca.ok());
  CHECK(fca->channels() == 32);
  CHECK(fca->heads() == 4);
  CHECK(fca->points() == 4);
  const double err = GoldenError(*file);
  CAPTURE(err);
  CHECK(err <= kGoldenTolerance);
}

TEST_CASE("FCA golden comparison detects perturbed weights, value bias included", "[model]") {
  // The value bias only enters through the in-map bilinear mass: a wrong treatment of the
  // padding would show here too.
  for (const char* name : {"value_proj.weight", "value_proj.bias", "sampling_offsets.bias",
                           "attention_weights.weight", "output_proj.weight"}) {
    const std::vector<uint8_t> bytes =
        core::testing::PerturbedCopy("fca.safetensors", name, 3, 1.1f);
    auto file = core::SafetensorsFile::FromBuffer(bytes);
    REQUIRE(file.ok());
    const double err = GoldenError(**file);
    CAPTURE(name, err);
    CHECK(err > kGoldenTolerance);
  }
}

TEST_CASE("FCA leaves non-query cells untouched and validates cells", "[model]") {
  auto file = OpenGolden("fca.safetensors");
  auto fca = Fca::Load(*file, "", {.heads = 4});
  REQUIRE(fca.ok());
  const core::Tensor original = ReadGolden(*file, "input.features");
  core::Tensor features = original;
  const int32_t cells[] = {5, 77};
  REQUIRE(fca->Apply(cells, features.view()).ok());
  int changed = 0;
  for (int64_t cell = 0; cell < original.shape().cells(); ++cell) {
    bool differs = false;
    for (int c = 0; c < 32; ++c) {
      differs |= features.channel_data(c)[cell] != original.channel_data(c)[cell];
    }
    changed += differs;
    if (cell != 5 && cell != 77) CHECK_FALSE(differs);
  }
  CHECK(changed == 2);

  REQUIRE(fca->Apply({}, features.view()).ok());  // no queries: no-op
  const int32_t outside[] = {3, 240};
  CHECK(fca->Apply(outside, features.view()).code() == StatusCode::kOutOfRange);
  const int32_t repeated[] = {3, 9, 3};
  CHECK(fca->Apply(repeated, features.view()).code() == StatusCode::kInvalidArgument);
  core::Tensor wrong(16, 12, 20);
  CHECK(fca->Apply(cells, wrong.view()).code() == StatusCode::kShapeMismatch);
}

TEST_CASE("FCA load checks heads against the shapes", "[model]") {
  auto file = OpenGolden("fca.safetensors");
  auto bad = Fca::Load(*file, "", {.heads = 3});
  REQUIRE_FALSE(bad.ok());
  CHECK(bad.status().code() == StatusCode::kInvalidArgument);
  auto missing = Fca::Load(*file, "fca.");
  REQUIRE_FALSE(missing.ok());
  CHECK(missing.status().code() == StatusCode::kNotFound);
}

}  // namespace
}  // namespace fadelink::model
