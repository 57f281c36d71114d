// The committed format-v1 messages (tests/testdata/codec, written once by make_golden.cc) must
// decode forever, to exactly the recorded header fields, cells and values.
#include <fstream>
#include <iterator>
#include <set>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "fadelink/codec/codec.h"

namespace fadelink::codec {
namespace {

std::vector<uint8_t> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

nlohmann::json Manifest() {
  std::ifstream in(std::string(FADELINK_TESTDATA_DIR) + "/codec/golden_v1.json");
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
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
    REQUIRE(dec.DecodeSparse(bytes, &s).ok());
    const MessageHeader& h = s.header;
    CHECK(h.version == 1);
    CHECK(h.height == e["height"].get<int>());
    CHECK(h.width == e["width"].get<int>());
    CHECK(h.channels == e["channels"].get<int>());
    CHECK(h.coded_channels == e["coded_channels"].get<int>());
    CHECK(h.k == e["k"].get<int64_t>());
    CHECK(QuantName(h.quant) == e["quant"].get<std::string>());
    CHECK(PolicyName(h.policy) == e["policy"].get<std::string>());
    CHECK(IndexCodingName(h.index_coding) == e["index_coding"].get<std::string>());
    CHECK(h.zstd == e["zstd"].get<bool>());
    CHECK(h.meta.sender_id == e["sender_id"].get<uint32_t>());
    CHECK(h.meta.frame_seq == e["frame_seq"].get<uint32_t>());
    CHECK(h.meta.timestamp_ns == e["timestamp_ns"].get<int64_t>());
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
      REQUIRE(dec.DecodeDense(bytes, &d, /*expand=*/false).ok());
      for (size_t i = 0; i < s.cells.size(); ++i)
        for (int c = 0; c < s.channels; ++c)
          CHECK(d.features.data()[c * h.cells() + s.cells[i]] == s.values[i * s.channels + c]);
    }
  }
  // The set covers every index coding and quantisation of v1.
  CHECK(codings == std::set<std::string>{"all", "bitmask", "delta", "u16", "u32"});
  CHECK(quants == std::set<std::string>{"fp32", "fp16", "bf16", "int8"});
}

}  // namespace
}  // namespace fadelink::codec
