// The committed format-v1 messages (tests/testdata/codec, written once by make_golden.cc) must
// decode forever, to exactly the recorded header fields, cells and values. The object lists and
// point clouds must also be what the encoder still writes for their inputs (golden_payloads.h),
// byte for byte.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <numeric>
#include <set>

#include "fadelink/codec/codec.h"
#include "golden_payloads.h"

namespace fadelink::codec {
namespace {

std::vector<uint8_t> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

nlohmann::json Manifest(const std::string& name = "golden_v1.json") {
  std::ifstream in(std::string(FADELINK_TESTDATA_DIR) + "/codec/" + name);
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
}

// The manifest entry of `file` (REQUIREs one).
const nlohmann::json& Entry(const nlohmann::json& manifest, const std::string& file) {
  const auto it = std::find_if(manifest.begin(), manifest.end(),
                               [&](const nlohmann::json& e) { return e["file"] == file; });
  REQUIRE(it != manifest.end());
  return *it;
}

void CheckSender(const SenderMeta& m, const nlohmann::json& e) {
  CHECK(m.sender == e["sender_id"].get<uint32_t>());
  CHECK(m.sequence == e["frame_seq"].get<uint32_t>());
  CHECK(m.stamp_ns == e["timestamp_ns"].get<int64_t>());
  CHECK(m.pose == e["pose"].get<std::array<float, 16>>());
}

std::vector<uint8_t> Bytes(std::initializer_list<int> v) { return {v.begin(), v.end()}; }
std::vector<uint8_t> Slice(const std::vector<uint8_t>& b, size_t off, size_t n) {
  REQUIRE(off + n <= b.size());
  return {b.begin() + static_cast<ptrdiff_t>(off), b.begin() + static_cast<ptrdiff_t>(off + n)};
}

TEST_CASE("golden v1 messages decode to their recorded contents", "[codec]") {
  const nlohmann::json manifest = Manifest();
  REQUIRE(manifest.size() >= 11);
  Decoder dec;
  std::set<std::string> codings, quants;
  for (const auto& e : manifest) {
    const std::string file = e["file"];
    CAPTURE(file);
    const auto bytes = ReadFile(std::string(FADELINK_TESTDATA_DIR) + "/codec/" + file);
    CHECK(bytes.size() == e["bytes"].get<size_t>());
    SparseMessage s;
    REQUIRE(dec.DecodeSparse(bytes, &s, Channels::kCoded).ok());
    const MessageHeader& h = s.header;
    CHECK(h.version == 1);
    CHECK(h.height == e["height"].get<int>());
    CHECK(h.width == e["width"].get<int>());
    CHECK(h.channels == e["channels"].get<int>());
    CHECK(h.compressed_channels == e["coded_channels"].get<int>());
    CHECK(h.k == e["k"].get<int64_t>());
    CHECK(QuantName(h.quant) == e["quant"].get<std::string>());
    CHECK(PolicyName(h.policy) == e["policy"].get<std::string>());
    CHECK(IndexCodingName(h.index_coding) == e["index_coding"].get<std::string>());
    CHECK(h.zstd == e["zstd"].get<bool>());
    CHECK(h.meta.sender == e["sender_id"].get<uint32_t>());
    CHECK(h.meta.sequence == e["frame_seq"].get<uint32_t>());
    CHECK(h.meta.stamp_ns == e["timestamp_ns"].get<int64_t>());
    CHECK(h.meta.pose == e["pose"].get<std::array<float, 16>>());
    CHECK(s.cells == e["cells"].get<std::vector<int32_t>>());
    CHECK(s.values == e["values"].get<std::vector<float>>());
    codings.insert(e["index_coding"].get<std::string>());
    quants.insert(e["quant"].get<std::string>());
    auto peek = Decoder::PeekHeader(bytes);
    REQUIRE(peek.ok());
    CHECK(peek->k == h.k);
    if (h.cells() * h.channels <= 1 << 20) {
      DenseMessage d;
      REQUIRE(dec.DecodeDense(bytes, &d, Channels::kCoded).ok());
      for (size_t i = 0; i < s.cells.size(); ++i)
        for (int c = 0; c < s.channels; ++c)
          CHECK(d.features.data()[c * h.cells() + s.cells[i]] == s.values[i * s.channels + c]);
    }
  }
  // The set covers every index coding and quantisation of v1.
  CHECK(codings == std::set<std::string>{"all", "bitmask", "delta", "u16", "u32"});
  CHECK(quants == std::set<std::string>{"fp32", "fp16", "bf16", "int8"});
}

TEST_CASE("golden object lists decode to their recorded boxes and re-encode to the same bytes",
          "[codec][golden]") {
  const nlohmann::json manifest = Manifest("golden_objects_v1.json");
  const auto goldens = testing::GoldenObjectLists();
  REQUIRE(manifest.size() == goldens.size());
  for (const auto& g : goldens) {
    CAPTURE(g.file);
    const nlohmann::json& e = Entry(manifest, g.file);
    const auto bytes = ReadFile(std::string(FADELINK_TESTDATA_DIR) + "/codec/" + g.file);
    REQUIRE(bytes.size() == e["bytes"].get<size_t>());
    CHECK(PayloadKindOf(bytes) == PayloadKind::kObjectList);
    // (a) The stored bytes decode to exactly the recorded values...
    ObjectListMessage msg;
    REQUIRE(DecodeObjectList(bytes, &msg).ok());
    CheckSender(msg.meta, e);
    const nlohmann::json& objects = e["objects"];
    REQUIRE(msg.boxes.size() == objects.size());
    for (size_t j = 0; j < msg.boxes.size(); ++j) {
      CAPTURE(j);
      const core::Box3d& b = msg.boxes[j];
      const nlohmann::json& o = objects[j];
      CHECK(b.x == o["x"].get<float>());
      CHECK(b.y == o["y"].get<float>());
      CHECK(b.z == o["z"].get<float>());
      CHECK(b.l == o["l"].get<float>());
      CHECK(b.w == o["w"].get<float>());
      CHECK(b.h == o["h"].get<float>());
      CHECK(b.yaw == o["yaw"].get<float>());
      CHECK(b.score == o["score"].get<float>());
      CHECK(ObjectClassName(msg.classes[j]) == o["class"].get<std::string>());
    }
    // ... which are the inputs, highest score first (ties in input order), within the
    // documented quantisation.
    std::vector<size_t> order;
    for (size_t i = 0; i < g.boxes.size(); ++i)
      if (g.boxes[i].score >= g.options.min_score) order.push_back(i);
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return g.boxes[a].score > g.boxes[b].score; });
    CHECK(order.size() == e["candidates"].get<size_t>());
    CHECK((msg.boxes.size() < order.size()) == e["budget_limited"].get<bool>());
    REQUIRE(msg.boxes.size() <= order.size());
    for (size_t j = 0; j < msg.boxes.size(); ++j) {
      CAPTURE(j);
      const core::Box3d& in = g.boxes[order[j]];
      const core::Box3d& b = msg.boxes[j];
      for (auto [got, want] : {std::pair{b.x, in.x}, {b.y, in.y}, {b.z, in.z}})
        CHECK(std::fabs(got - want) <= 0.005f + 1e-4f);
      for (auto [got, want] : {std::pair{b.l, in.l}, {b.w, in.w}, {b.h, in.h}})
        CHECK(std::fabs(got - std::max(want, 0.01f)) <= 0.005f + 1e-4f);
      CHECK(std::fabs(std::remainder(double{b.yaw} - in.yaw, 2 * M_PI)) <= 0.5e-4 + 1e-6);
      CHECK(std::fabs(b.score - in.score) <= 0.5f / 255 + 1e-6f);
      CHECK(msg.classes[j] == (g.classes.empty() ? ObjectClass::kUnknown : g.classes[order[j]]));
    }
    // (b) Today's encoder writes the same bytes for the same input.
    std::vector<uint8_t> again;
    REQUIRE(EncodeObjectList(g.boxes, g.classes, g.meta, g.options, &again).ok());
    CHECK(again == bytes);
  }
  // The layout itself, independent of the decoder: the edge list's header and first object
  // (x 327.67 m, y -327.67 m, z -1.23 m, l 655.35 m, w 1.6 m, h 1.5 m, yaw float(pi) -> -31416,
  // score 255, car).
  const auto edge = ReadFile(std::string(FADELINK_TESTDATA_DIR) + "/codec/v1_objects_edge.flob");
  CHECK(Slice(edge, 0, 8) == Bytes({'F', 'L', 'O', 'B', 1, 0, 8, 0}));
  CHECK(Slice(edge, 8, 4) == Bytes({7, 0, 0, 0}));
  CHECK(Slice(edge, 72, 16) == Bytes({0xff, 0x7f, 0x01, 0x80, 0x85, 0xff, 0xff, 0xff, 0xa0, 0x00,
                                      0x96, 0x00, 0x48, 0x85, 0xff, 0x01}));
}

TEST_CASE("golden point clouds decode to their recorded points and re-encode to the same bytes",
          "[codec][golden]") {
  const nlohmann::json manifest = Manifest("golden_points_v1.json");
  const auto goldens = testing::GoldenPointClouds();
  REQUIRE(manifest.size() == goldens.size());
  PointCloudEncoder enc;
  PointCloudDecoder dec;
  bool saw_zstd = false, saw_budget = false, saw_unsendable = false;
  for (const auto& g : goldens) {
    CAPTURE(g.file);
    const nlohmann::json& e = Entry(manifest, g.file);
    const auto bytes = ReadFile(std::string(FADELINK_TESTDATA_DIR) + "/codec/" + g.file);
    REQUIRE(bytes.size() == e["bytes"].get<size_t>());
    CHECK(PayloadKindOf(bytes) == PayloadKind::kPointCloud);
    // (a) The stored bytes decode to exactly the recorded header and points...
    PointCloudHeader h;
    std::vector<float> xyz;
    REQUIRE(dec.Decode(bytes, &h, &xyz).ok());
    CheckSender(h.meta, e);
    CHECK(h.zstd == e["zstd"].get<bool>());
    CHECK(h.scan_points == e["scan_points"].get<uint32_t>());
    CHECK(h.points == e["points"].get<uint32_t>());
    CHECK(h.body_bytes == e["body_bytes"].get<uint32_t>());
    CHECK(xyz == e["xyz"].get<std::vector<float>>());
    // ... each within 0.5 cm of an input point, in scan order.
    CHECK(h.scan_points * 3 == g.xyz.size());
    size_t next = 0;
    for (size_t j = 0; j < h.points; ++j) {
      while (next < h.scan_points &&
             !(std::fabs(xyz[3 * j] - g.xyz[3 * next]) <= 0.005f + 1e-4f &&
               std::fabs(xyz[3 * j + 1] - g.xyz[3 * next + 1]) <= 0.005f + 1e-4f &&
               std::fabs(xyz[3 * j + 2] - g.xyz[3 * next + 2]) <= 0.005f + 1e-4f))
        ++next;
      CAPTURE(j);
      CHECK(next < h.scan_points);
      ++next;
    }
    // (b) Today's encoder writes the same message for the same input.
    std::vector<uint8_t> again;
    PointCloudStats st;
    REQUIRE(enc.Encode(g.xyz, g.meta, g.options, &again, &st).ok());
    CHECK(st.unsendable == e["unsendable"].get<size_t>());
    CHECK(st.budget_limited == e["budget_limited"].get<bool>());
    if (!h.zstd) {
      CHECK(again == bytes);
    } else {
      // libzstd does not promise the same frame across its versions: the header up to the body
      // size, and the points, must match; the frame itself may differ.
      CHECK(Slice(again, 0, 80) == Slice(bytes, 0, 80));
      PointCloudHeader h2;
      std::vector<float> xyz2;
      REQUIRE(dec.Decode(again, &h2, &xyz2).ok());
      CHECK(h2.zstd);
      CHECK(xyz2 == xyz);
    }
    saw_zstd |= h.zstd;
    saw_budget |= st.budget_limited;
    saw_unsendable |= st.unsendable > 0;
  }
  CHECK(saw_zstd);
  CHECK(saw_budget);
  CHECK(saw_unsendable);
  // The layout itself, independent of the decoder: the edge cloud's counts (6 scanned, 4 sent,
  // 24-byte body) and its planar body (all x in cm, then all y, then all z).
  const auto edge = ReadFile(std::string(FADELINK_TESTDATA_DIR) + "/codec/v1_points_edge.flpc");
  CHECK(Slice(edge, 0, 8) == Bytes({'F', 'L', 'P', 'C', 1, 0, 0, 0}));
  CHECK(Slice(edge, 72, 12) == Bytes({6, 0, 0, 0, 4, 0, 0, 0, 24, 0, 0, 0}));
  CHECK(Slice(edge, 84, 24) == Bytes({0xff, 0x7f, 0x00, 0x00, 0x85, 0xff, 0xd2, 0x04,     // x
                                      0x01, 0x80, 0x00, 0x00, 0x38, 0x02, 0x5a, 0xfd,     // y
                                      0x00, 0x00, 0xff, 0xff, 0x42, 0xff, 0x32, 0x00}));  // z
}

}  // namespace
}  // namespace fadelink::codec
