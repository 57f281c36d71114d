#include "fadelink/core/npy.h"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fadelink/core/half.h"

namespace fadelink::core {
namespace {

using Catch::Matchers::Contains;

std::vector<uint8_t> FromHex(std::string_view hex) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2)
    out.push_back(static_cast<uint8_t>(std::stoi(std::string(hex.substr(i, 2)), nullptr, 16)));
  return out;
}

// An .npy file byte by byte: magic, version, little-endian header length, `dict` verbatim and
// `data_size` bytes of data.
std::vector<uint8_t> NpyBytes(const std::string& dict, size_t data_size, int major = 1,
                              int minor = 0) {
  std::vector<uint8_t> out = {
      0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<uint8_t>(major), static_cast<uint8_t>(minor)};
  const int length_bytes = major == 1 ? 2 : 4;
  for (int i = 0; i < length_bytes; ++i)
    out.push_back(static_cast<uint8_t>(dict.size() >> (8 * i)));
  out.resize(out.size() + dict.size() + data_size);
  std::copy(dict.begin(), dict.end(), out.begin() + 8 + length_bytes);
  return out;
}

StatusCode ParseCode(const std::vector<uint8_t>& bytes) {
  auto array = ParseNpy(bytes.data(), bytes.size());
  return array.ok() ? StatusCode::kOk : array.status().code();
}

std::string TempPath(const std::string& leaf) {
  return (std::filesystem::temp_directory_path() /
          ("fadelink_npy_" + std::to_string(::getpid()) + "_" + leaf))
      .string();
}

// numpy 1.24: np.save(f, np.array([[0, 1.5, -2], [65504, 1e-3, -0.0]], dtype='<f4')).
constexpr std::string_view kNumpyF4 =
    "934e554d5059010076007b276465736372273a20273c6634272c2027666f727472616e5f6f72646572273a2046"
    "616c73652c20277368617065273a2028322c2033292c207d202020202020202020202020202020202020202020"
    "202020202020202020202020202020202020202020202020202020202020202020202020200a000000000000c0"
    "3f000000c000e07f476f12833a00000080";
// np.save(f, np.array([1.0, -2.5, 0.0009765625], dtype='<f2')).
constexpr std::string_view kNumpyF2 =
    "934e554d5059010076007b276465736372273a20273c6632272c2027666f727472616e5f6f72646572273a2046"
    "616c73652c20277368617065273a2028332c292c207d2020202020202020202020202020202020202020202020"
    "202020202020202020202020202020202020202020202020202020202020202020202020200a003c00c10014";
// np.lib.format.write_array(f, np.array([1, 2, 3], dtype='<f4'), version=(2, 0)).
constexpr std::string_view kNumpyV2 =
    "934e554d50590200740000007b276465736372273a20273c6634272c2027666f727472616e5f6f72646572273a"
    "2046616c73652c20277368617065273a2028332c292c207d202020202020202020202020202020202020202020"
    "202020202020202020202020202020202020202020202020202020202020202020202020200a0000803f000000"
    "4000004040";

TEST_CASE("npy reads files written by numpy", "[core][npy]") {
  const auto f4 = FromHex(kNumpyF4);
  auto a = ParseNpy(f4.data(), f4.size());
  REQUIRE(a.ok());
  CHECK(a->shape == std::vector<int64_t>{2, 3});
  CHECK(a->values == std::vector<float>{0.0f, 1.5f, -2.0f, 65504.0f, 1e-3f, -0.0f});
  CHECK(std::signbit(a->values[5]));

  const auto f2 = FromHex(kNumpyF2);
  a = ParseNpy(f2.data(), f2.size());
  REQUIRE(a.ok());
  CHECK(a->shape == std::vector<int64_t>{3});
  CHECK(a->values == std::vector<float>{1.0f, -2.5f, 0.0009765625f});

  const auto v2 = FromHex(kNumpyV2);
  a = ParseNpy(v2.data(), v2.size());
  REQUIRE(a.ok());
  CHECK(a->shape == std::vector<int64_t>{3});
  CHECK(a->values == std::vector<float>{1.0f, 2.0f, 3.0f});
  // Version 3.0 is 2.0 with a UTF-8 header.
  auto v3 = v2;
  v3[6] = 3;
  CHECK(ParseCode(v3) == StatusCode::kOk);
}

TEST_CASE("npy writes the same bytes as numpy", "[core][npy]") {
  const std::vector<float> f4 = {0.0f, 1.5f, -2.0f, 65504.0f, 1e-3f, -0.0f};
  const int64_t shape23[] = {2, 3};
  auto bytes = SerializeNpy(shape23, f4);
  REQUIRE(bytes.ok());
  CHECK(*bytes == FromHex(kNumpyF4));
  const std::vector<float> f2 = {1.0f, -2.5f, 0.0009765625f};
  const int64_t shape3[] = {3};
  bytes = SerializeNpy(shape3, f2, /*as_half=*/true);
  REQUIRE(bytes.ok());
  CHECK(*bytes == FromHex(kNumpyF2));
  CHECK(SerializeNpy(shape3, f4).status().code() == StatusCode::kInvalidArgument);
  const int64_t negative[] = {-3};
  CHECK(SerializeNpy(negative, f2).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("npy header sizes stay 64-byte aligned for every rank", "[core][npy]") {
  for (const std::vector<int64_t>& shape :
       std::vector<std::vector<int64_t>>{{},
                                         {0},
                                         {7},
                                         {1, 1},
                                         {2, 3, 4},
                                         {1, 2, 3, 4},
                                         {123456789012, 0},
                                         {1, 1, 1, 1, 1, 1, 1, 1}}) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    const std::vector<float> values(static_cast<size_t>(n), 0.25f);
    auto bytes = SerializeNpy(shape, values);
    REQUIRE(bytes.ok());
    const size_t header_end = bytes->size() - values.size() * 4;
    CHECK(header_end % 64 == 0);
    CHECK((*bytes)[header_end - 1] == '\n');
    auto back = ParseNpy(bytes->data(), bytes->size());
    REQUIRE(back.ok());
    CHECK(back->shape == shape);
    CHECK(back->values == values);
  }
}

TEST_CASE("npy round trip through files, f4 and f2", "[core][npy]") {
  Tensor t(3, 4, 5);
  for (int64_t i = 0; i < t.size(); ++i) t.data()[i] = static_cast<float>(i) * 0.37f - 9.0f;
  const std::string path = TempPath("map.npy");
  REQUIRE(WriteNpy(path, t).ok());
  auto back = ReadNpyTensor(path);
  REQUIRE(back.ok());
  CHECK(back->shape() == t.shape());
  CHECK(std::equal(t.data(), t.data() + t.size(), back->data()));

  REQUIRE(WriteNpy(path, t, /*as_half=*/true).ok());
  auto half = ReadNpy(path);
  REQUIRE(half.ok());
  CHECK(half->shape == std::vector<int64_t>{3, 4, 5});
  for (int64_t i = 0; i < t.size(); ++i)
    CHECK(half->values[i] == HalfToFloat(FloatToHalf(t.data()[i])));

  // 2-D maps gain C = 1; a leading batch dim of 1 is dropped; other ranks are rejected.
  const std::vector<float> plane(6, 2.0f);
  REQUIRE(WriteNpy(path, {2, 3}, plane.data()).ok());
  back = ReadNpyTensor(path);
  REQUIRE(back.ok());
  CHECK(back->shape() == Shape3{1, 2, 3});
  REQUIRE(WriteNpy(path, {1, 1, 2, 3}, plane.data()).ok());
  back = ReadNpyTensor(path);
  REQUIRE(back.ok());
  CHECK(back->shape() == Shape3{1, 2, 3});
  REQUIRE(WriteNpy(path, {6}, plane.data()).ok());
  CHECK(ReadNpyTensor(path).status().code() == StatusCode::kShapeMismatch);
  REQUIRE(WriteNpy(path, {2, 1, 3}, plane.data()).ok());
  CHECK(ReadNpyTensor(path).ok());
  REQUIRE(WriteNpy(path, {2, 1, 1, 3}, plane.data()).ok());
  CHECK(ReadNpyTensor(path).status().code() == StatusCode::kShapeMismatch);
  CHECK(WriteNpy(path, {-1, 2}, plane.data()).code() == StatusCode::kInvalidArgument);
  std::filesystem::remove(path);

  CHECK(ReadNpy(TempPath("missing.npy")).status().code() == StatusCode::kNotFound);
  CHECK(WriteNpy("/nonexistent-dir/x.npy", t).code() == StatusCode::kIoError);
}

TEST_CASE("npy reads a version 2.0 header with odd padding and f2 at an odd address",
          "[core][npy]") {
  // Header of odd length: the f2 data starts at an odd offset.
  const std::string dict = "{'shape': (2,), 'fortran_order': False, 'descr': '<f2'} \n";
  REQUIRE((12 + dict.size()) % 2 == 1);
  auto bytes = NpyBytes(dict, 4, 2);
  const size_t data = 12 + dict.size();
  bytes[data] = 0x00;
  bytes[data + 1] = 0x3c;  // 1.0
  bytes[data + 2] = 0x00;
  bytes[data + 3] = 0x7c;  // +Inf
  auto a = ParseNpy(bytes.data(), bytes.size());
  REQUIRE(a.ok());
  CHECK(a->values[0] == 1.0f);
  CHECK(std::isinf(a->values[1]));
}

TEST_CASE("npy rejects malformed files with their codes", "[core][npy]") {
  const std::string good = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n";
  const auto with = [](const std::string& descr, const std::string& order,
                       const std::string& shape) {
    return "{'descr': " + descr + ", 'fortran_order': " + order + ", 'shape': " + shape + ", }\n";
  };
  REQUIRE(ParseCode(NpyBytes(good, 8)) == StatusCode::kOk);
  struct Case {
    const char* what;
    std::vector<uint8_t> bytes;
    StatusCode code;
  };
  auto bad_magic = NpyBytes(good, 8);
  bad_magic[1] = 'n';
  auto short_header = NpyBytes(good, 0);
  short_header.resize(short_header.size() - 5);
  const std::vector<Case> cases = {
      {"empty file", {}, StatusCode::kTruncated},
      {"magic only", {0x93, 'N', 'U', 'M'}, StatusCode::kTruncated},
      {"bad magic", bad_magic, StatusCode::kBadMagic},
      {"not npy at all", {'P', 'K', 3, 4, 0, 0, 0, 0, 0, 0}, StatusCode::kBadMagic},
      {"version 4.0", NpyBytes(good, 8, 4), StatusCode::kUnsupportedVersion},
      {"version 1.1", NpyBytes(good, 8, 1, 1), StatusCode::kUnsupportedVersion},
      {"version 0.0", NpyBytes(good, 8, 0), StatusCode::kUnsupportedVersion},
      {"no header length", {0x93, 'N', 'U', 'M', 'P', 'Y', 2, 0, 9}, StatusCode::kTruncated},
      {"header past the end", short_header, StatusCode::kTruncated},
      {"dict not a dict", NpyBytes("['descr']\n", 0), StatusCode::kParseError},
      {"unterminated dict", NpyBytes("{'descr': '<f4', 'fortran_order': False\n", 0),
       StatusCode::kParseError},
      {"missing shape", NpyBytes("{'descr': '<f4', 'fortran_order': False}\n", 0),
       StatusCode::kParseError},
      {"unknown key",
       NpyBytes("{'descr': '<f4', 'fortran_order': False, 'shape': (), 'x': 1}\n", 4),
       StatusCode::kParseError},
      {"repeated key",
       NpyBytes("{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': ()}\n", 4),
       StatusCode::kParseError},
      {"shape not a tuple", NpyBytes(with("'<f4'", "False", "[2]"), 8), StatusCode::kParseError},
      {"negative dim", NpyBytes(with("'<f4'", "False", "(-2,)"), 8), StatusCode::kParseError},
      {"dim beyond int64", NpyBytes(with("'<f4'", "False", "(99999999999999999999,)"), 8),
       StatusCode::kParseError},
      {"fortran_order not a bool", NpyBytes(with("'<f4'", "0", "(2,)"), 8),
       StatusCode::kParseError},
      {"descr not a string", NpyBytes(with("4", "False", "(2,)"), 8), StatusCode::kParseError},
      {"text after the dict", NpyBytes(good + "x", 8), StatusCode::kParseError},
      {"fortran_order True", NpyBytes(with("'<f4'", "True", "(2,)"), 8), StatusCode::kUnsupported},
      {"big-endian", NpyBytes(with("'>f4'", "False", "(2,)"), 8), StatusCode::kUnsupported},
      {"float64", NpyBytes(with("'<f8'", "False", "(2,)"), 16), StatusCode::kUnsupported},
      {"int32", NpyBytes(with("'<i4'", "False", "(2,)"), 8), StatusCode::kUnsupported},
      {"shape product overflow", NpyBytes(with("'<f4'", "False", "(4294967296, 4294967296)"), 8),
       StatusCode::kOutOfRange},
      {"truncated data", NpyBytes(good, 7), StatusCode::kTruncated},
      {"left-over data", NpyBytes(good, 9), StatusCode::kCorrupt},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    CHECK(ParseCode(c.bytes) == c.code);
  }
  // Messages say what was wrong.
  auto truncated = NpyBytes(good, 7);
  CHECK_THAT(ParseNpy(truncated.data(), truncated.size()).status().message(),
             Contains("needs 8 data bytes, file has 7"));
  auto be = NpyBytes(with("'>f4'", "False", "(2,)"), 8);
  CHECK_THAT(ParseNpy(be.data(), be.size()).status().message(), Contains("'>f4'"));
}

TEST_CASE("npy errors from a file carry its path", "[core][npy]") {
  const std::string path = TempPath("bad.npy");
  REQUIRE(WriteNpy(path, {2}, std::vector<float>{1, 2}.data()).ok());
  std::filesystem::resize_file(path, std::filesystem::file_size(path) - 1);
  auto a = ReadNpy(path);
  std::filesystem::remove(path);
  CHECK(a.status().code() == StatusCode::kTruncated);
  CHECK_THAT(a.status().message(), Contains(path));
}

}  // namespace
}  // namespace fadelink::core

namespace fadelink::core {
namespace {

// numpy 1.24: np.save of [[1, 2], [3, 255]] '|u1', [0.5, -1] '<f8', [[-7], [2**30]] '<i4'.
constexpr std::string_view kNumpyU1 =
    "934e554d5059010076007b276465736372273a20277c7531272c2027666f727472616e5f6f72646572273a2046"
    "616c73652c20277368617065273a2028322c2032292c207d20202020202020202020202020202020202020202020"
    "2020202020202020202020202020202020202020202020202020202020202020202020200a010203ff";
constexpr std::string_view kNumpyF8 =
    "934e554d5059010076007b276465736372273a20273c6638272c2027666f727472616e5f6f72646572273a2046"
    "616c73652c20277368617065273a2028322c292c207d202020202020202020202020202020202020202020202020"
    "2020202020202020202020202020202020202020202020202020202020202020202020200a000000000000e03f00"
    "0000000000f0bf";
constexpr std::string_view kNumpyI4 =
    "934e554d5059010076007b276465736372273a20273c6934272c2027666f727472616e5f6f72646572273a2046"
    "616c73652c20277368617065273a2028322c2031292c207d20202020202020202020202020202020202020202020"
    "2020202020202020202020202020202020202020202020202020202020202020202020200af9ffffff00000040";

std::vector<uint8_t> FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST_CASE("npy stream writer writes numpy's bytes for every dtype, in pieces", "[core][npy]") {
  const std::string path = TempPath("stream.npy");
  {
    auto w = NpyStreamWriter::Create(path, NpyDtype::kUint8, {2, 2});
    REQUIRE(w.ok());
    const uint8_t first[] = {1, 2, 3}, last[] = {255};
    REQUIRE((*w)->Append(std::span<const uint8_t>(first)).ok());
    CHECK_FALSE(std::filesystem::exists(path));  // only the partial file until Finish
    REQUIRE((*w)->Append(std::span<const uint8_t>(last)).ok());
    REQUIRE((*w)->Finish().ok());
  }
  CHECK(FileBytes(path) == FromHex(kNumpyU1));
  CHECK_FALSE(std::filesystem::exists(path + ".partial"));
  {
    auto w = NpyStreamWriter::Create(path, NpyDtype::kFloat64, {2});
    REQUIRE(w.ok());
    const double values[] = {0.5, -1.0};
    REQUIRE((*w)->Append(std::span<const double>(values)).ok());
    REQUIRE((*w)->Finish().ok());
  }
  CHECK(FileBytes(path) == FromHex(kNumpyF8));
  {
    auto w = NpyStreamWriter::Create(path, NpyDtype::kInt32, {2, 1});
    REQUIRE(w.ok());
    const int32_t values[] = {-7, 1 << 30};
    REQUIRE((*w)->Append(std::span<const int32_t>(values)).ok());
    REQUIRE((*w)->Finish().ok());
  }
  CHECK(FileBytes(path) == FromHex(kNumpyI4));
  {  // f4 and f2 headers are SerializeNpy's
    auto w = NpyStreamWriter::Create(path, NpyDtype::kFloat32, {2, 3});
    REQUIRE(w.ok());
    const float f4[] = {0.0f, 1.5f, -2.0f, 65504.0f, 1e-3f, -0.0f};
    REQUIRE((*w)->Append(std::span<const float>(f4)).ok());
    REQUIRE((*w)->Finish().ok());
  }
  CHECK(FileBytes(path) == FromHex(kNumpyF4));
  std::filesystem::remove(path);
}

TEST_CASE("npy stream writer leaves no file behind unless every byte arrived", "[core][npy]") {
  const std::string path = TempPath("short.npy");
  std::filesystem::remove(path);
  const float one[] = {1.0f};
  {
    auto w = NpyStreamWriter::Create(path, NpyDtype::kFloat32, {2});
    REQUIRE(w.ok());
    REQUIRE((*w)->Append(std::span<const float>(one)).ok());
    const Status short_finish = (*w)->Finish();
    CHECK(short_finish.code() == StatusCode::kFailedPrecondition);
    CHECK_THAT(short_finish.message(), Contains("4 of 8 data bytes"));
  }  // destroyed unfinished: the partial file goes too
  CHECK_FALSE(std::filesystem::exists(path));
  CHECK_FALSE(std::filesystem::exists(path + ".partial"));
  {
    auto w = NpyStreamWriter::Create(path, NpyDtype::kFloat32, {1});
    REQUIRE(w.ok());
    const float two[] = {1.0f, 2.0f};
    CHECK((*w)->Append(std::span<const float>(two)).code() == StatusCode::kOutOfRange);
    REQUIRE((*w)->Append(std::span<const float>(one)).ok());
    REQUIRE((*w)->Finish().ok());
    CHECK((*w)->Append(std::span<const float>(one)).code() == StatusCode::kFailedPrecondition);
  }
  CHECK(std::filesystem::exists(path));
  CHECK(NpyStreamWriter::Create(path, NpyDtype::kUint8, {-1}).status().code() ==
        StatusCode::kInvalidArgument);
  const auto missing = NpyStreamWriter::Create("/nonexistent-dir/x.npy", NpyDtype::kUint8, {1});
  CHECK(missing.status().code() == StatusCode::kIoError);
  CHECK_THAT(missing.status().message(), Contains("/nonexistent-dir/x.npy.partial"));
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace fadelink::core
