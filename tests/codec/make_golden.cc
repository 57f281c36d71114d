// Writes the golden format-v1 messages and their manifests (tests/testdata/codec): BEV
// ("FLNK", golden_v1.json), object lists ("FLOB", golden_objects_v1.json) and point clouds
// ("FLPC", golden_points_v1.json). Not a test: run it only to add messages for a new format
// version; the v1 files must stay as committed and decode forever (golden_test.cc checks them).
//   fadelink_codec_make_golden <output dir>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"
#include "golden_payloads.h"
#include "test_util.h"

namespace fc = fadelink::codec;
using fadelink::codec::testing::MakeMaps;
using fadelink::codec::testing::MakeMeta;

namespace {

nlohmann::json Describe(const std::string& file, const std::vector<uint8_t>& bytes) {
  fc::Decoder dec;
  fc::SparseMessage s;
  const fadelink::Status st = dec.DecodeSparse(bytes, &s, fc::Channels::kCoded);
  if (!st.ok()) {
    std::fprintf(stderr, "%s does not decode: %s\n", file.c_str(), st.ToString().c_str());
    std::exit(1);
  }
  const fc::MessageHeader& h = s.header;
  nlohmann::json j;
  j["file"] = file;
  j["bytes"] = bytes.size();
  j["height"] = h.height;
  j["width"] = h.width;
  j["channels"] = h.channels;
  j["coded_channels"] = h.compressed_channels;
  j["k"] = h.k;
  j["quant"] = fc::QuantName(h.quant);
  j["policy"] = fc::PolicyName(h.policy);
  j["index_coding"] = fc::IndexCodingName(h.index_coding);
  j["zstd"] = h.zstd;
  j["sender_id"] = h.meta.sender;
  j["frame_seq"] = h.meta.sequence;
  j["timestamp_ns"] = h.meta.stamp_ns;
  j["pose"] = h.meta.pose;
  j["cells"] = s.cells;
  j["values"] = s.values;  // float -> double is exact
  return j;
}

void Save(const std::string& dir, const std::string& file, const std::vector<uint8_t>& bytes) {
  std::ofstream(dir + "/" + file, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
  std::printf("%-28s %6zu bytes\n", file.c_str(), bytes.size());
}

void Write(const std::string& dir, const std::string& file, const std::vector<uint8_t>& bytes,
           nlohmann::json* manifest) {
  Save(dir, file, bytes);
  manifest->push_back(Describe(file, bytes));
}

void Fail(const std::string& file, const fadelink::Status& st) {
  std::fprintf(stderr, "%s: %s\n", file.c_str(), st.ToString().c_str());
  std::exit(1);
}

// Saves an object list or point cloud; its manifest entry starts with the file and sender.
nlohmann::json SavePayload(const std::string& dir, const std::string& file,
                           const std::vector<uint8_t>& bytes, const fc::SenderMeta& m) {
  Save(dir, file, bytes);
  return {{"file", file},
          {"bytes", bytes.size()},
          {"sender_id", m.sender},
          {"frame_seq", m.sequence},
          {"timestamp_ns", m.stamp_ns},
          {"pose", m.pose}};
}

// The object lists (golden_objects_v1.json): encoder stats and every decoded box.
nlohmann::json WriteObjectLists(const std::string& dir) {
  nlohmann::json manifest = nlohmann::json::array();
  for (const auto& g : fadelink::codec::testing::GoldenObjectLists()) {
    std::vector<uint8_t> bytes;
    fc::ObjectListStats st;
    fadelink::Status s = fc::EncodeObjectList(g.boxes, g.classes, g.meta, g.options, &bytes, &st);
    fc::ObjectListMessage msg;
    if (s.ok()) s = fc::DecodeObjectList(bytes, &msg);
    if (!s.ok()) Fail(g.file, s);
    nlohmann::json j = SavePayload(dir, g.file, bytes, msg.meta);
    j["candidates"] = st.candidates;
    j["budget_limited"] = st.budget_limited;
    j["objects"] = nlohmann::json::array();
    for (size_t i = 0; i < msg.boxes.size(); ++i) {
      const fadelink::core::Box3d& b = msg.boxes[i];
      j["objects"].push_back({{"x", b.x},
                              {"y", b.y},
                              {"z", b.z},
                              {"l", b.l},
                              {"w", b.w},
                              {"h", b.h},
                              {"yaw", b.yaw},
                              {"score", b.score},
                              {"class", fc::ObjectClassName(msg.classes[i])}});
    }
    manifest.push_back(std::move(j));
  }
  return manifest;
}

// The point clouds (golden_points_v1.json): header, encoder stats and the decoded points.
nlohmann::json WritePointClouds(const std::string& dir) {
  nlohmann::json manifest = nlohmann::json::array();
  fc::PointCloudEncoder enc;
  fc::PointCloudDecoder dec;
  for (const auto& g : fadelink::codec::testing::GoldenPointClouds()) {
    std::vector<uint8_t> bytes;
    fc::PointCloudStats st;
    fc::PointCloudHeader h;
    std::vector<float> xyz;
    fadelink::Status s = enc.Encode(g.xyz, g.meta, g.options, &bytes, &st);
    if (s.ok()) s = dec.Decode(bytes, &h, &xyz);
    if (!s.ok()) Fail(g.file, s);
    nlohmann::json j = SavePayload(dir, g.file, bytes, h.meta);
    j["zstd"] = h.zstd;
    j["scan_points"] = h.scan_points;
    j["points"] = h.points;
    j["body_bytes"] = h.body_bytes;
    j["unsendable"] = st.unsendable;
    j["budget_limited"] = st.budget_limited;
    j["xyz"] = xyz;  // float -> double is exact
    manifest.push_back(std::move(j));
  }
  return manifest;
}

std::vector<uint8_t> Encode(const fc::EncoderOptions& o, const fc::EncodeInput& in,
                            const fc::MessageMeta& meta) {
  auto enc = fc::Encoder::Create(o);
  std::vector<uint8_t> bytes;
  fadelink::Status st = enc.ok() ? (*enc)->Encode(in, meta, &bytes) : enc.status();
  if (!st.ok()) {
    std::fprintf(stderr, "encode failed: %s\n", st.ToString().c_str());
    std::exit(1);
  }
  return bytes;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUTPUT_DIR\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  nlohmann::json manifest = nlohmann::json::array();
  const int h = 8, w = 12;
  const auto meta = MakeMeta(h, w);
  {
    const auto m = MakeMaps(4, h, w, 101);
    fc::EncoderOptions o;
    o.policy = fc::Policy::kTopK;
    o.ratio = 0.1f;
    Write(dir, "v1_topk_fp16_delta.flnk", Encode(o, m.input(), meta), &manifest);
    o.policy = fc::Policy::kFadeLead;
    o.quant = fc::Quant::kFp32;
    Write(dir, "v1_fadelead_fp32.flnk", Encode(o, m.input(), meta), &manifest);
    o.policy = fc::Policy::kWhere2comm;
    o.quant = fc::Quant::kBf16;
    Write(dir, "v1_where2comm_bf16.flnk", Encode(o, m.input(), meta), &manifest);
    o.policy = fc::Policy::kThreshold;
    o.threshold = 0.8f;
    o.ratio = 1.0f;
    o.quant = fc::Quant::kInt8;
    Write(dir, "v1_threshold_int8.flnk", Encode(o, m.input(), meta), &manifest);
    o = {};
    o.policy = fc::Policy::kCosdh;
    o.ratio = 0.5f;
    Write(dir, "v1_cosdh_fp16_bitmask.flnk", Encode(o, m.input(), meta), &manifest);
    o = {};
    o.policy = fc::Policy::kNone;
    Write(dir, "v1_none.flnk", Encode(o, m.input(), meta), &manifest);
    o.policy = fc::Policy::kCbp;
    o.ratio = 0.05f;
    o.cbp.r = 0.1f;
    o.cbp.tau = 0.05f;
    Write(dir, "v1_cbp_fp16.flnk", Encode(o, m.input(), meta), &manifest);
  }
  {
    auto m = MakeMaps(8, h, w, 102);
    for (int64_t i = 0; i < m.features.size(); ++i)
      if (i % 7 != 0) m.features.data()[i] = 0.0f;
    fc::EncoderOptions o;
    o.policy = fc::Policy::kDense;
    o.zstd_level = 3;
    Write(dir, "v1_dense_fp16_all_zstd.flnk", Encode(o, m.input(), meta), &manifest);
  }
  {
    const auto m = MakeMaps(8, h, w, 103);
    fadelink::codec::testing::Lcg rng(5);
    fadelink::core::RowMatrixXf ew(3, 8), dw(8, 3);
    for (int64_t i = 0; i < ew.size(); ++i) ew.data()[i] = rng.Uniform() - 0.5f;
    for (int64_t i = 0; i < dw.size(); ++i) dw.data()[i] = rng.Uniform() - 0.5f;
    auto lc = fadelink::model::LinearCompressor::FromWeights(ew, Eigen::VectorXf::Zero(3), dw,
                                                             Eigen::VectorXf::Zero(8));
    fc::EncoderOptions o;
    o.policy = fc::Policy::kFadeLead;
    o.ratio = 0.2f;
    o.compressor = lc->get();
    Write(dir, "v1_fadelead_cprime3.flnk", Encode(o, m.input(), meta), &manifest);
  }
  {
    // Three cells 16384+ apart on a 200 x 200 grid: 3-byte varints lose to raw u16.
    const int hh = 200, ww = 200;
    auto m = MakeMaps(1, hh, ww, 104);
    for (int64_t i = 0; i < hh * ww; ++i) m.confidence.data()[i] = 0.0f;
    for (int cell : {100, 20000, 39999}) m.confidence.data()[cell] = 1.0f;
    fc::EncoderOptions o;
    o.policy = fc::Policy::kTopK;
    o.ratio = 3.0f / (hh * ww);
    o.quant = fc::Quant::kFp32;
    Write(dir, "v1_topk_u16.flnk", Encode(o, m.input(), MakeMeta(hh, ww)), &manifest);
  }
  {
    // Raw u32 needs gaps of 2^28 cells, so this one is assembled directly (a 20000 x 20000 grid
    // is too large to encode from maps in a test).
    fc::MessageHeader hd;
    hd.height = hd.width = 20000;
    hd.channels = hd.compressed_channels = 1;
    hd.k = 2;
    hd.quant = fc::Quant::kFp32;
    hd.policy = fc::Policy::kTopK;
    hd.index_coding = fc::IndexCoding::kRawU32;
    hd.meta = MakeMeta(20000, 20000);
    const std::vector<int32_t> cells = {5, 300000000};
    const float values[2] = {1.5f, -2.25f};
    hd.index_bytes = 8;
    hd.payload_bytes = 8;
    hd.body_bytes = 16;
    std::vector<uint8_t> bytes(fc::kHeaderSize + 16 + fc::kChecksumSize);
    fc::internal::WriteHeader(hd, bytes.data());
    fc::internal::WriteIndex(hd.index_coding, cells, hd.cells(), bytes.data() + fc::kHeaderSize);
    std::memcpy(bytes.data() + fc::kHeaderSize + 8, values, 8);
    fc::internal::Put<uint64_t>(bytes.data() + fc::kHeaderSize + 16,
                                fc::internal::Checksum(bytes.data(), fc::kHeaderSize + 16));
    Write(dir, "v1_raw_u32.flnk", bytes, &manifest);
  }
  std::ofstream(dir + "/golden_v1.json") << manifest.dump(1) << "\n";
  std::ofstream(dir + "/golden_objects_v1.json") << WriteObjectLists(dir).dump(1) << "\n";
  std::ofstream(dir + "/golden_points_v1.json") << WritePointClouds(dir).dump(1) << "\n";
  return 0;
}
