// BevBackbone against PyTorch's BaseBEVBackbone + shrink_conv + ReLU (golden file written by
// tests/python/make_golden_model.py) and the loader's errors on malformed checkpoints.
#include "fadelink/model/backbone.h"

#include <catch2/catch.hpp>
#include <functional>
#include <string>
#include <vector>

#include "model_golden.h"

namespace fadelink::model {
namespace {

using core::testing::kGoldenTolerance;
using core::testing::MaxRelativeError;
using core::testing::OpenGolden;
using core::testing::ReadGolden;

// A copy of the golden's tensors of case `prefix` (without the prefix), each passed through
// `edit` (return false to drop it; it may change the shape and values).
using Edit =
    std::function<bool(std::string& name, std::vector<int64_t>& shape, std::vector<float>& values)>;
struct EditedFile {
  std::vector<uint8_t> bytes;  // outlives `file`, which views it
  std::unique_ptr<core::SafetensorsFile> file;
  const core::SafetensorsFile& operator*() const { return *file; }
};
EditedFile EditedCase(const core::SafetensorsFile& golden, const std::string& prefix,
                      const Edit& edit) {
  core::SafetensorsWriter writer;
  for (const core::TensorInfo& info : golden.tensors()) {
    if (info.name.rfind(prefix, 0) != 0) continue;
    std::string name = info.name.substr(prefix.size());
    if (name == "input" || name == "output") continue;
    std::vector<int64_t> shape = info.shape;
    std::vector<float> values;
    REQUIRE(golden.ReadFloat(info.name, {}, &values).ok());
    if (!edit(name, shape, values)) continue;
    REQUIRE(writer.AddFloat(name, shape, values).ok());
  }
  EditedFile edited{writer.Serialize(), nullptr};
  auto file = core::SafetensorsFile::FromBuffer(edited.bytes);
  REQUIRE(file.ok());
  edited.file = std::move(file).value();
  return edited;
}

TEST_CASE("BevBackbone matches PyTorch's BaseBEVBackbone + shrink_conv", "[model][backbone]") {
  auto file = OpenGolden("backbone.safetensors");
  struct Expect {
    const char* name;
    int blocks, in, out;
    std::vector<int> strides, totals;
  };
  const Expect cases[] = {{"a", 2, 8, 16, {1, 2}, {1, 2}}, {"b", 3, 5, 8, {2, 1, 2}, {2, 2, 4}}};
  for (const Expect& e : cases) {
    INFO("case " << e.name);
    auto net = BevBackbone::Load(*file, std::string(e.name) + ".");
    INFO(net.status().ToString());
    REQUIRE(net.ok());
    CHECK(net->blocks() == e.blocks);
    CHECK(net->in_channels() == e.in);
    CHECK(net->out_channels() == e.out);
    for (int i = 0; i < e.blocks; ++i) {
      CHECK(net->block_stride(i) == e.strides[i]);
      CHECK(net->total_stride(i) == e.totals[i]);
    }
    const core::Tensor input = ReadGolden(*file, std::string(e.name) + ".input");
    const core::Tensor expected = ReadGolden(*file, std::string(e.name) + ".output");
    core::Tensor out;
    REQUIRE(net->Run(input, &out).ok());
    CHECK(MaxRelativeError(out, expected) <= kGoldenTolerance);
    // Scratch reuse: a second run gives the same numbers.
    core::Tensor again;
    REQUIRE(net->Run(input, &again).ok());
    CHECK(MaxRelativeError(again, out) == 0.0);
  }
}

TEST_CASE("BevBackbone rejects wrong inputs", "[model][backbone]") {
  auto file = OpenGolden("backbone.safetensors");
  auto net = BevBackbone::Load(*file, "a.");
  REQUIRE(net.ok());
  core::Tensor out;
  CHECK(net->Run(core::Tensor(7, 12, 20), &out).code() == StatusCode::kShapeMismatch);
  const Status odd = net->Run(core::Tensor(8, 13, 20), &out);
  CHECK(odd.code() == StatusCode::kShapeMismatch);
  CHECK_THAT(odd.message(), Catch::Contains("multiple of its total stride 2"));
}

TEST_CASE("BevBackbone loader errors name the tensor", "[model][backbone]") {
  auto golden = OpenGolden("backbone.safetensors");
  auto drop = [](const std::string& victim) -> Edit {
    return [victim](std::string& name, std::vector<int64_t>&, std::vector<float>&) {
      return name != victim;
    };
  };
  SECTION("no backbone at all") {
    auto file = EditedCase(*golden, "a.", [](std::string& name, auto&, auto&) {
      return name.rfind("backbone.blocks.0.", 0) != 0;
    });
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kNotFound);
    CHECK_THAT(net.status().message(), Catch::Contains("backbone.blocks.0.1.weight"));
  }
  SECTION("a missing BatchNorm statistic") {
    auto file = EditedCase(*golden, "a.", drop("backbone.blocks.1.5.running_var"));
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kNotFound);
    CHECK_THAT(net.status().message(), Catch::Contains("backbone.blocks.1.5.running_var"));
  }
  SECTION("a missing deblock") {
    auto file = EditedCase(*golden, "a.", drop("backbone.deblocks.1.0.weight"));
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kNotFound);
    CHECK_THAT(net.status().message(), Catch::Contains("backbone.deblocks.1.0.weight"));
  }
  SECTION("a missing shrink_conv") {
    auto file = EditedCase(*golden, "a.", drop("shrink_conv.bias"));
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kNotFound);
    CHECK_THAT(net.status().message(), Catch::Contains("shrink_conv.bias"));
  }
  SECTION("a conv that does not chain") {
    auto file = EditedCase(*golden, "a.", [](std::string& name, auto& shape, auto& values) {
      if (name == "backbone.blocks.0.4.weight") {  // [8, 8, 3, 3] -> [8, 4, 3, 3]
        shape[1] = 4;
        values.resize(8 * 4 * 9);
      }
      return true;
    });
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kShapeMismatch);
    CHECK_THAT(net.status().message(), Catch::Contains("backbone.blocks.0.4.weight"));
  }
  SECTION("deblock kernels that are not a product of strides") {
    // Case b's deblocks upsample by 2, 2, 4; make the last 3 (a 4 x 4 kernel becomes 3 x 3).
    auto file = EditedCase(*golden, "b.", [](std::string& name, auto& shape, auto& values) {
      if (name == "backbone.deblocks.2.0.weight") {
        shape[2] = shape[3] = 3;
        values.resize(shape[0] * shape[1] * 9);
      }
      return true;
    });
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kShapeMismatch);
    CHECK_THAT(net.status().message(), Catch::Contains("backbone.deblocks.2.0.weight"));
    CHECK_THAT(net.status().message(), Catch::Contains("not a multiple of the previous"));
  }
  SECTION("a block stride Conv3x3 does not have") {
    auto file = EditedCase(*golden, "b.", [](std::string& name, auto& shape, auto& values) {
      if (name == "backbone.deblocks.2.0.weight") {  // 4 -> 8: block 2 stride 4
        shape[2] = shape[3] = 8;
        values.resize(shape[0] * shape[1] * 64);
      }
      return true;
    });
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kUnsupported);
    CHECK_THAT(net.status().message(), Catch::Contains("block 2 stride 4"));
  }
  SECTION("a non-square deblock kernel") {
    auto file = EditedCase(*golden, "a.", [](std::string& name, auto& shape, auto& values) {
      if (name == "backbone.deblocks.1.0.weight") {
        shape[3] = 1;
        values.resize(shape[0] * shape[1] * shape[2]);
      }
      return true;
    });
    const auto net = BevBackbone::Load(*file);
    CHECK(net.status().code() == StatusCode::kShapeMismatch);
    CHECK_THAT(net.status().message(), Catch::Contains("square"));
  }
}

}  // namespace
}  // namespace fadelink::model
