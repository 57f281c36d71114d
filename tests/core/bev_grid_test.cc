#include "fadelink/core/bev_grid.h"

#include <catch2/catch.hpp>

namespace fadelink::core {
namespace {

TEST_CASE("BEV grid presets have the paper's shapes", "[core]") {
  CHECK(BevGrid::Opv2v().width() == 176);
  CHECK(BevGrid::Opv2v().height() == 48);
  CHECK(BevGrid::V2xR().width() == 176);
  CHECK(BevGrid::DairV2x().width() == 126);
  CHECK(BevGrid::DairV2x().height() == 50);
  CHECK(BevGrid::Opv2v().cell_size() == Approx(1.6f));
  CHECK(BevGrid::Opv2v().Validate().ok());
  CHECK(BevGrid::DairV2x().Validate().ok());
}

TEST_CASE("BEV grid maps cells to metres and back", "[core]") {
  const BevGrid g = BevGrid::Opv2v();
  int row = -1, col = -1;
  REQUIRE(g.CellOf(0.1f, 0.1f, &row, &col));
  CHECK(row == 24);
  CHECK(col == 88);
  CHECK(g.CellCenterX(88) == Approx(0.8f));
  CHECK(g.CellCenterY(24) == Approx(0.8f));
  REQUIRE(g.CellOf(-140.8f, -38.4f, &row, &col));
  CHECK(row == 0);
  CHECK(col == 0);
  CHECK_FALSE(g.CellOf(140.8f, 0.0f, &row, &col));
  CHECK_FALSE(g.CellOf(0.0f, -38.5f, &row, &col));
}

TEST_CASE("BEV grid rejects impossible specs and names", "[core]") {
  BevGrid g = BevGrid::Opv2v();
  g.x_max = g.x_min;
  CHECK(g.Validate().code() == StatusCode::kInvalidArgument);
  g = BevGrid::Opv2v();
  g.x_max += 0.5f;
  CHECK(g.Validate().code() == StatusCode::kInvalidArgument);
  CHECK(BevGrid::FromName("DAIR").ok());
  CHECK(BevGrid::FromName("kitti").status().code() == StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fadelink::core
