#include <catch2/catch.hpp>

#include "codec_internal.h"
#include "test_util.h"

namespace fadelink::codec::internal {
namespace {

std::vector<uint8_t> Write(IndexCoding coding, const std::vector<int32_t>& cells, int64_t n) {
  std::vector<uint8_t> out(IndexBytes(coding, cells, n));
  WriteIndex(coding, cells, n, out.data());
  return out;
}

TEST_CASE("every index coding round-trips and the smallest one is chosen", "[codec]") {
  const int64_t n = 1000;
  const std::vector<std::vector<int32_t>> sets = {
      {}, {0}, {999}, {0, 1, 2, 3}, {5, 130, 131, 900, 999}, {0, 127, 128, 16511, 16512}};
  for (const auto& cells : sets) {
    const int64_t nn = cells.empty() || cells.back() < n ? n : 20000;
    for (IndexCoding c : {IndexCoding::kBitmask, IndexCoding::kDeltaVarint, IndexCoding::kRawU16,
                          IndexCoding::kRawU32}) {
      const auto bytes = Write(c, cells, nn);
      std::vector<int32_t> back;
      REQUIRE(ReadIndex(c, bytes, static_cast<int64_t>(cells.size()), nn, &back).ok());
      CHECK(back == cells);
    }
  }
  std::vector<int32_t> all(64);
  for (int i = 0; i < 64; ++i) all[i] = i;
  size_t bytes = 99;
  CHECK(ChooseIndexCoding(all, 64, &bytes) == IndexCoding::kAll);
  CHECK(bytes == 0);
  // Sparse: delta varint (1 byte per small gap) beats u16 and the bitmask.
  CHECK(ChooseIndexCoding(std::vector<int32_t>{10, 20, 30}, 1000, &bytes) ==
        IndexCoding::kDeltaVarint);
  CHECK(bytes == 3);
  // Dense half: the bitmask (125 bytes) beats 500 varints.
  std::vector<int32_t> half;
  for (int i = 0; i < 1000; i += 2) half.push_back(i);
  CHECK(ChooseIndexCoding(half, 1000, &bytes) == IndexCoding::kBitmask);
  CHECK(bytes == 125);
  // Gaps needing 3-byte varints: u16 (2 bytes) wins.
  CHECK(ChooseIndexCoding(std::vector<int32_t>{20000, 40000, 60000}, 65536, &bytes) ==
        IndexCoding::kRawU16);
  CHECK(bytes == 6);
  // Beyond 65536 cells u16 does not apply; 5-byte varints lose to u32.
  CHECK(IndexBytes(IndexCoding::kRawU16, std::vector<int32_t>{1}, 65537) == SIZE_MAX);
  CHECK(ChooseIndexCoding(std::vector<int32_t>{300000000, 600000000}, 700000000, &bytes) ==
        IndexCoding::kRawU32);
  CHECK(bytes == 8);
  CHECK(ChooseIndexCoding(std::vector<int32_t>{}, 100, &bytes) == IndexCoding::kDeltaVarint);
  CHECK(bytes == 0);
}

TEST_CASE("malformed index sections are rejected with specific codes", "[codec]") {
  std::vector<int32_t> out;
  auto code = [&](IndexCoding c, std::vector<uint8_t> bytes, int64_t k, int64_t n) {
    return ReadIndex(c, bytes, k, n, &out).code();
  };
  // u16: unsorted, duplicate, out of range.
  CHECK(code(IndexCoding::kRawU16, {5, 0, 3, 0}, 2, 100) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kRawU16, {3, 0, 3, 0}, 2, 100) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kRawU16, {3, 0, 100, 0}, 2, 100) == StatusCode::kOutOfRange);
  CHECK(code(IndexCoding::kRawU16, {3, 0, 7}, 2, 100) == StatusCode::kCorrupt);
  // u32.
  CHECK(code(IndexCoding::kRawU32, {9, 0, 0, 0, 2, 0, 0, 0}, 2, 100) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kRawU32, {200, 0, 0, 0}, 1, 100) == StatusCode::kOutOfRange);
  // delta: duplicate (delta 0), out of range, truncated, trailing, overlong, non-canonical.
  CHECK(code(IndexCoding::kDeltaVarint, {4, 0}, 2, 100) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kDeltaVarint, {50, 50}, 2, 100) == StatusCode::kOutOfRange);
  CHECK(code(IndexCoding::kDeltaVarint, {0x85}, 1, 1000) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kDeltaVarint, {1, 2}, 1, 100) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kDeltaVarint, {0xff, 0xff, 0xff, 0xff, 0x7f}, 1, 100) ==
        StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kDeltaVarint, {0x81, 0x00}, 1, 100) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kDeltaVarint, {0xff, 0xff, 0xff, 0xff, 0x0f}, 1, int64_t{1} << 33) ==
        StatusCode::kOk);
  // bitmask: popcount != k, padding bits set, wrong size.
  CHECK(code(IndexCoding::kBitmask, {0x03, 0x00}, 1, 16) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kBitmask, {0x01, 0x00}, 2, 16) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kBitmask, {0x01, 0x10}, 2, 12) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kBitmask, {0x01}, 1, 16) == StatusCode::kCorrupt);
  CHECK(code(IndexCoding::kBitmask, {0x01, 0x08}, 2, 12) == StatusCode::kOk);
  CHECK(out == std::vector<int32_t>{0, 11});
  // all: only k == H*W.
  CHECK(code(IndexCoding::kAll, {}, 3, 4) == StatusCode::kCorrupt);
}

}  // namespace
}  // namespace fadelink::codec::internal
