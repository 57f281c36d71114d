#include "fadelink/core/channel_compressor.h"

#include <catch2/catch.hpp>
#include <random>

#include "reference_ops.h"

namespace fadelink::core {
namespace {

using testing::MaxError;
using testing::RandomTensor;

TEST_CASE("IdentityCompressor copies cells and maps", "[core][compressor]") {
  std::mt19937 rng(1);
  const Tensor map = RandomTensor({6, 3, 4}, rng);
  IdentityCompressor identity(6);
  CHECK(identity.is_pointwise());
  CHECK(identity.out_channels() == 6);
  Tensor out;
  identity.CompressMap(map, &out);
  CHECK(MaxError(out, map) == 0.0);
  RowMatrixXf cells = map.matrix().transpose(), back;
  identity.DecompressCells(cells, &back);
  CHECK(back == cells);
}

}  // namespace
}  // namespace fadelink::core
