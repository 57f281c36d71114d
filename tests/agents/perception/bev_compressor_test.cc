#include "fadelink/agents/perception/bev_compressor.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/pose.h"

namespace fadelink::agents {
namespace {

// A BEV frame of a few vehicles and a building, as the agent encodes it.
BevFrame EncodedScene(int channels, bool context = true) {
  const std::vector<Obstacle> world = {{{12, 3, 0.8, 4.5, 1.8, 1.6, 0.3}, 1},
                                       {{-8, -6, 1.2, 5.2, 2.0, 2.4, 1.2}, 2},
                                       {{25, -10, 1.6, 9.0, 2.5, 3.2, -0.2}, 3},
                                       {{0, 20, 6, 20, 6, 12, 0}, kLabelBuilding}};
  Lidar lidar(LidarOptions{});
  PointCloud cloud;
  lidar.Scan(core::LevelPose(0, 0, 1.8, 0.0), world, 7, &cloud);
  BevEncoderOptions o;
  o.channels = channels;
  o.context = context;
  BevEncoder enc = BevEncoder::Create(o).value();
  BevFrame bev;
  REQUIRE(enc.Encode(cloud, 1.8, &bev).ok());
  return bev;
}

// One codec message of `bev` with the bev16 compressor at 1 %.
std::vector<uint8_t> Bev16Message(const BevFrame& bev, const BevHeightCompressor& comp,
                                  codec::Policy policy, codec::Quant quant = codec::Quant::kFp16,
                                  codec::EncodeStats* stats = nullptr) {
  codec::EncoderOptions eo;
  eo.policy = policy;
  eo.ratio = 0.01f;
  eo.quant = quant;
  eo.compressor = &comp;
  auto enc = codec::Encoder::Create(eo);
  REQUIRE(enc.ok());
  codec::MessageMeta meta;
  meta.grid = core::BevGrid::Opv2v();
  codec::EncodeInput in;
  in.features = bev.features;
  in.confidence = bev.confidence;
  in.density = bev.density;
  std::vector<uint8_t> msg;
  REQUIRE((*enc)->Encode(in, meta, &msg, stats).ok());
  return msg;
}

TEST_CASE("bev16 keeps occupancy and heights exactly at every non-wall cell",
          "[agents][bev_compressor]") {
  for (int channels : {bev::kGeometric, bev::kWithContext}) {
    const BevFrame bev = EncodedScene(channels);
    const BevHeightCompressor comp(channels);
    REQUIRE(comp.out_channels() == 16);
    core::Tensor coded, rebuilt;
    comp.CompressMap(bev.features, &coded);
    comp.DecompressMap(coded, &rebuilt);
    REQUIRE(rebuilt.shape() == bev.features.shape());
    const core::Tensor& f = bev.features;
    int vehicle_cells = 0, wall_cells = 0;
    for (int y = 0; y < f.height(); ++y)
      for (int x = 0; x < f.width(); ++x) {
        const bool wall = f.at(bev::kLogTall, y, x) > 0;
        bool any = false;
        for (int s = 0; s < 16; ++s) {
          const float occ = wall ? 0.0f : f.at(bev::kOccupancy + s, y, x);
          const float h = wall ? 0.0f : f.at(bev::kSubHeight + s, y, x);
          REQUIRE(rebuilt.at(bev::kOccupancy + s, y, x) == occ);
          REQUIRE(rebuilt.at(bev::kSubHeight + s, y, x) == h);
          // Band points are >= 0.3 m: a height is set exactly where the sub-cell is occupied.
          REQUIRE((h > 0) == (occ > 0));
          any |= occ > 0;
        }
        REQUIRE(rebuilt.at(bev::kSeen, y, x) == (any ? 1.0f : 0.0f));
        REQUIRE(rebuilt.at(bev::kLogTall, y, x) == 0.0f);
        REQUIRE(rebuilt.at(bev::kSubGround, y, x) == 0.0f);
        if (any) {
          ++vehicle_cells;
          CHECK(rebuilt.at(bev::kConfidence, y, x) > 0.0f);
          if (channels == bev::kWithContext)
            REQUIRE(rebuilt.at(64 + bev::kOccupancy, y, x) == rebuilt.at(bev::kOccupancy, y, x));
        }
        wall_cells += wall;
      }
    CHECK(vehicle_cells > 10);
    CHECK(wall_cells > 3);
  }
}

TEST_CASE("bev16 messages do not depend on the context channels, except CBP's",
          "[agents][bev_compressor]") {
  const BevFrame with = EncodedScene(bev::kWithContext),
                 without = EncodedScene(bev::kWithContext, false);
  const BevHeightCompressor comp(bev::kWithContext);
  auto message = [&](const BevFrame& bev, codec::Policy policy) {
    return Bev16Message(bev, comp, policy);
  };
  for (codec::Policy p : {codec::Policy::kFadeLead, codec::Policy::kTopK,
                          codec::Policy::kWhere2comm, codec::Policy::kThreshold}) {
    INFO(codec::PolicyName(p));
    CHECK(message(with, p) == message(without, p));
  }
  // CBP mines background cells by their similarity over all C channels (NeedsBevContext).
  CHECK(message(with, codec::Policy::kCbp) != message(without, codec::Policy::kCbp));
}

TEST_CASE("bev16 through the codec: the cells sent decode to the same occupancy and heights",
          "[agents][bev_compressor]") {
  const BevFrame bev = EncodedScene(bev::kWithContext);
  const BevHeightCompressor comp(bev::kWithContext);
  codec::EncodeStats st;
  const std::vector<uint8_t> msg =
      Bev16Message(bev, comp, codec::Policy::kFadeLead, codec::Quant::kFp32, &st);
  REQUIRE(st.k > 10);
  codec::DecoderOptions dopt;
  dopt.compressor = &comp;
  codec::Decoder dec(dopt);
  codec::SparseMessage sm;
  REQUIRE(dec.DecodeSparse(msg, &sm, codec::Channels::kExpanded).ok());
  REQUIRE(sm.channels == bev::kWithContext);
  const int64_t cells = int64_t{bev.features.height()} * bev.features.width();
  int occupied = 0;
  for (size_t i = 0; i < sm.cells.size(); ++i) {
    const int64_t c = sm.cells[i];
    const float* row = sm.values.data() + i * sm.channels;
    const bool wall = bev.features.data()[bev::kLogTall * cells + c] > 0;
    for (int s = 0; s < 16; ++s) {
      const float occ = wall ? 0.0f : bev.features.data()[(bev::kOccupancy + s) * cells + c];
      const float h = wall ? 0.0f : bev.features.data()[(bev::kSubHeight + s) * cells + c];
      REQUIRE(row[bev::kOccupancy + s] == occ);
      REQUIRE(row[bev::kSubHeight + s] == h);
      occupied += occ > 0;
    }
  }
  CHECK(occupied > 20);
  // fp16 on the wire: heights within half an fp16 step, occupancy still exact.
  const std::vector<uint8_t> msg16 =
      Bev16Message(bev, comp, codec::Policy::kFadeLead, codec::Quant::kFp16);
  REQUIRE(dec.DecodeSparse(msg16, &sm, codec::Channels::kExpanded).ok());
  for (size_t i = 0; i < sm.cells.size(); ++i) {
    const int64_t c = sm.cells[i];
    const bool wall = bev.features.data()[bev::kLogTall * cells + c] > 0;
    for (int s = 0; s < 16; ++s) {
      const float h = wall ? 0.0f : bev.features.data()[(bev::kSubHeight + s) * cells + c];
      REQUIRE(sm.values[i * sm.channels + bev::kOccupancy + s] == (h > 0 ? 1.0f : 0.0f));
      REQUIRE(std::fabs(sm.values[i * sm.channels + bev::kSubHeight + s] - h) <= h * 1e-3f);
    }
  }
}

}  // namespace
}  // namespace fadelink::agents
