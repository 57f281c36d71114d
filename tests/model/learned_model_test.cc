// End-to-end parity of LearnedModel with PyTorch's FadeLeadModel.forward on one recorded frame
// of the test split on the model's full grid: the shipped models/fadelead and the fixture
// tests/testdata/model/learned/fixture.safetensors written from it by
// tests/python/make_learned_fixture.py (whose top explains it); and the loader's errors.
#include "fadelink/model/learned_model.h"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "fadelink/core/half.h"
#include "fadelink/core/ops.h"
#include "fadelink/model/evaluation.h"
#include "fadelink/model/fusion.h"
#include "model_golden.h"

namespace fadelink::model {
namespace {

using core::testing::ReadInt32;
using core::testing::ReadValues;

constexpr double kFeatureTolerance = 1e-4;  // relative to the largest reference value
constexpr double kBoxTolerance = 1e-3;      // metres (and radians for the yaw)

std::string LearnedDir() { return std::string(FADELINK_MODELS_DIR) + "/fadelead"; }
std::string FixturePath() {
  return std::string(FADELINK_TESTDATA_DIR) + "/model/learned/fixture.safetensors";
}

double MaxRelative(std::span<const float> a, std::span<const float> b) {
  REQUIRE(a.size() == b.size());
  return core::testing::MaxRelativeError(a.data(), b.data(), static_cast<int64_t>(a.size()));
}

// [cells, C] rows of a C x H x W map.
std::vector<float> AtCells(core::ConstTensorView map, std::span<const int32_t> cells) {
  std::vector<float> out;
  out.reserve(cells.size() * map.channels());
  for (int32_t cell : cells) {
    for (int c = 0; c < map.channels(); ++c) out.push_back(map.channel_data(c)[cell]);
  }
  return out;
}

struct Fixture {
  std::unique_ptr<core::SafetensorsFile> file;
  int agents = 0, k = 0;
  std::vector<core::Tensor> bev, density;
  std::vector<float> pairwise;  // [A, A, 4, 4]
  std::vector<core::Box3d> gt;

  std::string Meta(const std::string& key) const {
    const auto it = file->metadata().find(key);
    REQUIRE(it != file->metadata().end());
    return it->second;
  }
};

std::vector<core::Box3d> ReadBoxes(const core::SafetensorsFile& file, const std::string& name,
                                   const std::string& scores) {
  const std::vector<float> v = ReadValues(file, name);
  std::vector<float> s = scores.empty() ? std::vector<float>() : ReadValues(file, scores);
  std::vector<core::Box3d> boxes(v.size() / 7);
  for (size_t i = 0; i < boxes.size(); ++i) {
    const float* b = v.data() + 7 * i;
    boxes[i] = {b[0], b[1], b[2], b[3], b[4], b[5], b[6], s.empty() ? 1.0f : s[i]};
  }
  return boxes;
}

// The dense BEV and density maps from their stored cells and palette (the generator's layout).
Fixture ReadFixture(const LearnedModel& model) {
  Fixture fx;
  auto file = core::SafetensorsFile::Open(FixturePath());
  INFO(file.status().ToString());
  REQUIRE(file.ok());
  fx.file = std::move(file).value();
  fx.agents = std::stoi(fx.Meta("agents"));
  fx.k = std::stoi(fx.Meta("k"));
  const int h = model.grid().height(), w = model.grid().width(), c = model.config().in_channels;
  for (int j = 0; j < fx.agents; ++j) {
    const std::string p = "input.bev" + std::to_string(j) + ".";
    const std::vector<int32_t> cells = ReadInt32(*fx.file, p + "cells");
    const std::vector<int32_t> rows = ReadInt32(*fx.file, p + "rows");
    const std::vector<float> palette = ReadValues(*fx.file, p + "palette");
    const std::vector<float> dens = ReadValues(*fx.file, "input.density" + std::to_string(j));
    REQUIRE(rows.size() == cells.size());
    REQUIRE(dens.size() == cells.size());
    core::Tensor bev(c, h, w), density(1, h, w);
    for (size_t i = 0; i < cells.size(); ++i) {
      for (int ch = 0; ch < c; ++ch) bev.channel_data(ch)[cells[i]] = palette[rows[i] * c + ch];
      density.data()[cells[i]] = dens[i];
    }
    fx.bev.push_back(std::move(bev));
    fx.density.push_back(std::move(density));
  }
  fx.pairwise = ReadValues(*fx.file, "input.pairwise");
  REQUIRE(fx.pairwise.size() == size_t(16) * fx.agents * fx.agents);
  fx.gt = ReadBoxes(*fx.file, "input.gt", "");
  return fx;
}

TEST_CASE("LearnedModel reproduces PyTorch's forward on a full-grid frame", "[model][learned]") {
  auto loaded = LearnedModel::Load(LearnedDir());
  INFO(loaded.status().ToString());
  REQUIRE(loaded.ok());
  LearnedModel& model = **loaded;
  const LearnedConfig& cfg = model.config();
  CHECK(cfg.variant == "fadelead");
  CHECK(cfg.selection == SelectionKind::kDensity);
  CHECK(cfg.fca);
  CHECK(cfg.fusion == FusionKind::kFaf);
  CHECK(cfg.channels == 64);
  CHECK(cfg.compressed_channels == 16);
  REQUIRE(model.compressor() != nullptr);
  const Fixture fx = ReadFixture(model);
  const int h = model.grid().height(), w = model.grid().width();
  REQUIRE(h * w == 48 * 176);

  std::vector<core::Tensor> features(fx.agents);
  for (int j = 0; j < fx.agents; ++j) REQUIRE(model.Encode(fx.bev[j], &features[j]).ok());
  const std::vector<int32_t> probes = ReadInt32(*fx.file, "output.probe_cells");
  CHECK(MaxRelative(AtCells(features[0], probes), ReadValues(*fx.file, "output.ego_features")) <=
        kFeatureTolerance);

  // Each neighbour: score, selection, FCA, the sent code, decoded and warped into the ego frame.
  std::vector<core::Tensor> warped(fx.agents - 1), warped_masks(fx.agents - 1);
  core::Tensor score, code, decoded, mask(1, h, w);
  std::vector<int32_t> cells;
  std::vector<uint16_t> half;
  for (int j = 1; j < fx.agents; ++j) {
    INFO("neighbour " << j);
    const std::string n = std::to_string(j);
    REQUIRE(model.SelectionScore(features[j], fx.density[j], &score).ok());
    model.SelectCells(score, fx.k, &cells);
    CHECK(cells == ReadInt32(*fx.file, "output.cells" + n));
    CHECK(MaxRelative(AtCells(score, cells), ReadValues(*fx.file, "output.score" + n)) <=
          kFeatureTolerance);
    REQUIRE(model.Enrich(cells, features[j].view()).ok());
    CHECK(MaxRelative(AtCells(features[j], cells), ReadValues(*fx.file, "output.features" + n)) <=
          kFeatureTolerance);
    model.compressor()->CompressMap(features[j], &code);
    half.resize(code.size());
    core::FloatToHalfRow(code.data(), half.data(), half.size());
    core::HalfToFloatRow(half.data(), code.data(), half.size());
    // An fp32 difference can move a value across an fp16 rounding boundary: one fp16 step.
    CHECK(MaxRelative(AtCells(code, cells), ReadValues(*fx.file, "output.code" + n)) <= 1e-3);
    mask.SetZero();
    for (int32_t cell : cells) mask.data()[cell] = 1.0f;
    for (int c = 0; c < code.channels(); ++c) {
      code.plane(c).array() *= mask.plane(0).array();
    }
    model.compressor()->DecompressMap(code, &decoded);
    for (int c = 0; c < decoded.channels(); ++c) decoded.plane(c).array() *= mask.plane(0).array();
    const std::span<const float, 16> t(fx.pairwise.data() + 16 * j, 16);  // T[0, j]
    core::WarpAffine(decoded, t, cfg.cell_size, &warped[j - 1]);
    core::WarpAffine(mask, t, cfg.cell_size, &warped_masks[j - 1]);
  }
  const std::vector<core::ConstTensorView> shared(warped.begin(), warped.end()),
      masks(warped_masks.begin(), warped_masks.end());
  core::Tensor fused;
  REQUIRE(model.Fuse(features[0], shared, masks, &fused).ok());
  CHECK(MaxRelative(AtCells(fused, probes), ReadValues(*fx.file, "output.fused")) <=
        kFeatureTolerance);

  std::vector<core::Box3d> boxes;
  REQUIRE(model.Detect(fused, &boxes).ok());
  const std::vector<core::Box3d> expected = ReadBoxes(*fx.file, "output.boxes", "output.scores");
  REQUIRE(boxes.size() == expected.size());
  for (size_t i = 0; i < boxes.size(); ++i) {
    INFO("box " << i);
    const core::Box3d &a = boxes[i], &b = expected[i];
    for (const auto& [x, y] : {std::pair{a.x, b.x},
                               {a.y, b.y},
                               {a.z, b.z},
                               {a.l, b.l},
                               {a.w, b.w},
                               {a.h, b.h},
                               {a.yaw, b.yaw}}) {
      CHECK(std::fabs(x - y) <= kBoxTolerance);
    }
    CHECK(std::fabs(a.score - b.score) <= 1e-4);
  }
  ApEvaluator ap;
  ap.AddFrame(boxes, fx.gt);
  CHECK(std::fabs(ap.AveragePrecision(0) - std::stod(fx.Meta("ap30"))) <= 1e-3);
  CHECK(std::fabs(ap.AveragePrecision(1) - std::stod(fx.Meta("ap50"))) <= 1e-3);
  CHECK(std::fabs(ap.AveragePrecision(2) - std::stod(fx.Meta("ap70"))) <= 1e-3);
  // The sparse-input fusion gives the same map.
  std::vector<core::SparseMap> sparse(fx.agents - 1);
  for (int j = 0; j + 1 < fx.agents; ++j) {
    sparse[j].Reset(warped[j].channels(), h, w);
    for (int64_t cell = 0; cell < int64_t{h} * w; ++cell) {
      const float m = warped_masks[j].data()[cell];
      if (m == 0.0f) continue;
      float* row = sparse[j].Append(static_cast<int32_t>(cell), m);
      for (int c = 0; c < warped[j].channels(); ++c) row[c] = warped[j].channel_data(c)[cell];
    }
  }
  const std::vector<core::SparseMapView> views(sparse.begin(), sparse.end());
  core::Tensor fused_sparse;
  REQUIRE(model.Fuse(features[0], views, &fused_sparse).ok());
  CHECK(core::testing::MaxRelativeError(fused_sparse, fused) <= 1e-5);
  // A clone computes the same.
  auto clone = model.Clone();
  core::Tensor again;
  REQUIRE(clone->Encode(fx.bev[0], &again).ok());
  CHECK(core::testing::MaxRelativeError(again, [&] {
          core::Tensor ego;
          REQUIRE(model.Encode(fx.bev[0], &ego).ok());
          return ego;
        }()) == 0.0);
}

// A copy of the shipped model's folder with config.json edited.
class EditedModelDir {
 public:
  // `drop`: a tensor left out of the copied model.safetensors (dtypes kept).
  explicit EditedModelDir(const std::function<void(nlohmann::json&)>& edit,
                          const std::string& drop = "") {
    dir_ = std::filesystem::temp_directory_path() /
           ("fadelink_learned_" + std::to_string(getpid()) + "_" + std::to_string(counter_++));
    std::filesystem::create_directories(dir_);
    auto model = core::SafetensorsFile::Open(LearnedDir() + "/model.safetensors");
    REQUIRE(model.ok());
    core::SafetensorsWriter writer;
    for (const core::TensorInfo& info : (*model)->tensors()) {
      if (info.name == drop) continue;
      REQUIRE(writer.Add(info.name, info.dtype, info.shape, info.bytes).ok());
    }
    REQUIRE(writer.Write((dir_ / "model.safetensors").string()).ok());
    std::ifstream in(LearnedDir() + "/config.json");
    nlohmann::json j = nlohmann::json::parse(in);
    edit(j);
    std::ofstream(dir_ / "config.json") << j.dump();
  }
  ~EditedModelDir() { std::filesystem::remove_all(dir_); }
  const std::filesystem::path& path() const { return dir_; }

 private:
  static inline int counter_ = 0;
  std::filesystem::path dir_;
};

TEST_CASE("LearnedModel fuses sparse and dense neighbours alike for every fusion kind",
          "[model][learned]") {
  // The test model's tensors serve every variant's stages (where2comm selects on
  // confidence.conv, smoothed; no_faf and where2comm leave faf.* unused).
  const std::pair<const char*, FusionKind> variants[] = {{"fadelead", FusionKind::kFaf},
                                                         {"no_faf", FusionKind::kMax},
                                                         {"where2comm", FusionKind::kAttention},
                                                         {"single", FusionKind::kNone}};
  for (const auto& [variant, fusion] : variants) {
    INFO(variant);
    const std::string name = variant;
    EditedModelDir d([&](nlohmann::json& j) { j["config"]["variant"] = name; });
    auto loaded = LearnedModel::Load(d.path());
    INFO(loaded.status().ToString());
    REQUIRE(loaded.ok());
    LearnedModel& model = **loaded;
    CHECK(model.config().fusion == fusion);
    const int c = model.config().channels, h = model.grid().height(), w = model.grid().width();
    std::mt19937 rng(11);
    std::normal_distribution<float> normal(0.0f, 1.0f);
    std::bernoulli_distribution sent(0.05);
    core::Tensor ego(c, h, w);
    for (int64_t i = 0; i < ego.size(); ++i) ego.data()[i] = normal(rng);
    std::vector<core::Tensor> maps(2, core::Tensor(c, h, w)), masks(2, core::Tensor(1, h, w));
    std::vector<core::SparseMap> cells(2);
    for (int j = 0; j < 2; ++j) {
      cells[j].Reset(c, h, w);
      for (int64_t cell = 0; cell < int64_t{h} * w; ++cell) {
        if (!sent(rng)) continue;
        const float m = j == 0 ? 1.0f : 0.5f;
        masks[j].data()[cell] = m;
        float* row = cells[j].Append(static_cast<int32_t>(cell), m);
        for (int ch = 0; ch < c; ++ch) row[ch] = maps[j].channel_data(ch)[cell] = normal(rng);
      }
    }
    const std::vector<core::ConstTensorView> map_views(maps.begin(), maps.end()),
        mask_views(masks.begin(), masks.end());
    const std::vector<core::SparseMapView> cell_views(cells.begin(), cells.end());
    core::Tensor dense, sparse;
    REQUIRE(model.Fuse(ego, map_views, mask_views, &dense).ok());
    REQUIRE(model.Fuse(ego, cell_views, &sparse).ok());
    CHECK(core::testing::MaxRelativeError(sparse, dense) <= 1e-5);
    if (fusion == FusionKind::kNone) CHECK(core::testing::MaxRelativeError(dense, ego) == 0.0);
    if (fusion == FusionKind::kAttention) {
      core::Tensor expected;
      REQUIRE(AttentionFusion(ego, map_views, &expected).ok());
      CHECK(core::testing::MaxRelativeError(dense, expected) == 0.0);
    }
  }
}

// Every model folder under FADELINK_LEARNED_DIRS (default: the shipped models/) loads and runs
// one agent's frame; ctest also runs it on scripts/train.sh --smoke's runs (tests/CMakeLists.txt).
TEST_CASE("every trained model folder loads and runs one frame", "[model][learned]") {
  const char* env = std::getenv("FADELINK_LEARNED_DIRS");
  const std::filesystem::path root = env ? env : FADELINK_MODELS_DIR;
  int loaded = 0;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(root, ec)) {
    if (!std::filesystem::exists(entry.path() / "config.json") ||
        !std::filesystem::exists(entry.path() / "model.safetensors"))
      continue;
    INFO(entry.path().string());
    auto model = LearnedModel::Load(entry.path());
    INFO(model.status().ToString());
    REQUIRE(model.ok());
    LearnedModel& m = **model;
    const int h = m.grid().height(), w = m.grid().width();
    core::Tensor bev(m.config().in_channels, h, w), density(1, h, w), features, score, code;
    core::Tensor decoded, mask(1, h, w), fused;
    for (int64_t i = 0; i < bev.size(); i += 5) bev.data()[i] = 0.5f;
    for (int64_t i = 0; i < density.size(); i += 3) density.data()[i] = 4.0f;
    REQUIRE(m.Encode(bev, &features).ok());
    std::vector<core::ConstTensorView> shared, masks;
    if (m.config().selection != SelectionKind::kNone) {
      REQUIRE(m.SelectionScore(features, density, &score).ok());
      // The score is the raw confidence's, refined or smoothed per variant.
      core::Tensor confidence, rescored;
      REQUIRE(m.Confidence(features, &confidence).ok());
      CHECK(confidence.shape() == core::Shape3{1, h, w});
      CHECK(confidence.matrix().minCoeff() > 0.0f);
      CHECK(confidence.matrix().maxCoeff() < 1.0f);
      REQUIRE(m.ScoreFromConfidence(confidence, density, &rescored).ok());
      CHECK(core::testing::MaxRelativeError(rescored, score) == 0.0);
      std::vector<int32_t> cells;
      m.SelectCells(score, 84, &cells);
      CHECK(cells.size() == 84);
      REQUIRE(m.Enrich(cells, features.view()).ok());
      for (int32_t c : cells) mask.data()[c] = 1.0f;
      if (m.compressor()) {
        m.compressor()->CompressMap(features, &code);
        CHECK(code.channels() == m.config().compressed_channels);
        for (int c = 0; c < code.channels(); ++c) code.plane(c).array() *= mask.plane(0).array();
        m.compressor()->DecompressMap(code, &decoded);
        // What the receiver runs: the decoder around the sent cells only.
        core::Tensor around;
        m.compressor()->DecompressSparseMap(code, cells, &around);
        const double scale = decoded.matrix().cwiseAbs().maxCoeff();
        CHECK((around.matrix() - decoded.matrix()).cwiseAbs().maxCoeff() <= 1e-6 * scale);
        const int c = decoded.channels();
        std::vector<float> rows(cells.size() * c);
        m.compressor()->DecompressAtCells(code, cells, rows.data());
        double worst = 0;
        for (size_t i = 0; i < cells.size(); ++i) {
          for (int ch = 0; ch < c; ++ch) {
            worst = std::max(
                worst, double{std::abs(rows[i * c + ch] - decoded.channel_data(ch)[cells[i]])});
          }
        }
        CHECK(worst <= 1e-6 * scale);
        shared.push_back(decoded);
      } else {
        shared.push_back(features);
      }
      masks.push_back(mask);
    }
    REQUIRE(m.Fuse(features, shared, masks, &fused).ok());
    CHECK(fused.channels() == m.config().channels);
    std::vector<core::Box3d> boxes;
    REQUIRE(m.Detect(fused, &boxes).ok());
    ++loaded;
  }
  CHECK(loaded >= 7);  // fadelead, no_cbp, no_fca, no_faf, where2comm, cosdh, single (+ pretrain)
}

TEST_CASE("LearnedModel::Load errors name the file and the key", "[model][learned]") {
  SECTION("a missing key") {
    EditedModelDir d([](nlohmann::json& j) { j["config"]["select"].erase("ratio"); });
    const auto m = LearnedModel::Load(d.path());
    CHECK(m.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(m.status().message(),
               Catch::Contains("config.json: key config.select.ratio: missing"));
  }
  SECTION("an unknown variant") {
    EditedModelDir d([](nlohmann::json& j) { j["config"]["variant"] = "v2vnet"; });
    const auto m = LearnedModel::Load(d.path());
    CHECK(m.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(m.status().message(), Catch::Contains("config.variant"));
  }
  SECTION("a value of the wrong type") {
    EditedModelDir d([](nlohmann::json& j) { j["config"]["fp16"] = "yes"; });
    const auto m = LearnedModel::Load(d.path());
    CHECK(m.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(m.status().message(), Catch::Contains("config.fp16: expected true or false"));
  }
  SECTION("strides the tensors do not have") {
    EditedModelDir d([](nlohmann::json& j) { j["config"]["backbone"]["layer_strides"] = {1, 1}; });
    const auto m = LearnedModel::Load(d.path());
    CHECK(m.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(m.status().message(), Catch::Contains("config.backbone.layer_strides"));
  }
  SECTION("another cell size than the grid's") {
    EditedModelDir d([](nlohmann::json& j) { j["cell_size"] = 0.8; });
    const auto m = LearnedModel::Load(d.path());
    CHECK(m.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(m.status().message(), Catch::Contains("cell_size"));
  }
  SECTION("a missing tensor") {
    EditedModelDir d([](nlohmann::json&) {}, "faf.proj_out.bias");
    const auto m = LearnedModel::Load(d.path());
    CHECK(m.status().code() == StatusCode::kNotFound);
    CHECK_THAT(m.status().message(), Catch::Contains("faf.proj_out.bias"));
  }
  SECTION("the single-agent variant selects nothing") {
    EditedModelDir d([](nlohmann::json& j) { j["config"]["variant"] = "single"; });
    auto m = LearnedModel::Load(d.path());
    REQUIRE(m.ok());
    CHECK((*m)->compressor() == nullptr);
    core::Tensor features(64, 48, 176), score;
    CHECK((*m)->SelectionScore(features, {}, &score).code() == StatusCode::kFailedPrecondition);
  }
  SECTION("no folder") {
    const auto m = LearnedModel::Load("/nonexistent/model");
    CHECK(m.status().code() == StatusCode::kNotFound);
    CHECK_THAT(m.status().message(), Catch::Contains("/nonexistent/model/config.json"));
  }
}

}  // namespace
}  // namespace fadelink::model
