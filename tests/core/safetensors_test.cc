#include "fadelink/core/safetensors.h"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "fadelink/core/half.h"

namespace fadelink::core {
namespace {

using Catch::Matchers::Contains;

// A file laid out byte by byte: 8-byte little-endian length, `header` verbatim, `data_size`
// bytes of data (0, 1, 2, ...).
std::vector<uint8_t> RawFile(const std::string& header, size_t data_size,
                             uint64_t declared_length = UINT64_MAX) {
  const uint64_t n = declared_length == UINT64_MAX ? header.size() : declared_length;
  std::vector<uint8_t> out(8 + header.size() + data_size);
  for (int i = 0; i < 8; ++i) out[i] = static_cast<uint8_t>(n >> (8 * i));
  std::copy(header.begin(), header.end(), out.begin() + 8);
  for (size_t i = 0; i < data_size; ++i) out[8 + header.size() + i] = static_cast<uint8_t>(i);
  return out;
}

Status ParseStatus(const std::vector<uint8_t>& bytes) {
  auto file = SafetensorsFile::FromBuffer(bytes);
  return file.ok() ? OkStatus() : file.status();
}

std::string TempPath(const std::string& leaf) {
  return (std::filesystem::temp_directory_path() /
          ("fadelink_st_" + std::to_string(::getpid()) + "_" + leaf))
      .string();
}

std::vector<uint8_t> RandomBytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<uint8_t> out(n);
  for (auto& b : out) b = static_cast<uint8_t>(rng());
  return out;
}

TEST_CASE("safetensors dtype names and sizes", "[core][safetensors]") {
  const std::pair<DType, size_t> sizes[] = {{DType::kF32, 4}, {DType::kF16, 2}, {DType::kBF16, 2},
                                            {DType::kI8, 1},  {DType::kU8, 1},  {DType::kI32, 4},
                                            {DType::kI64, 8}, {DType::kBool, 1}};
  for (auto [dtype, size] : sizes) {
    CHECK(DTypeSize(dtype) == size);
    auto back = DTypeFromName(DTypeName(dtype));
    REQUIRE(back.ok());
    CHECK(*back == dtype);
  }
  CHECK(DTypeFromName("F64").status().code() == StatusCode::kUnsupported);
  CHECK(DTypeFromName("f32").status().code() == StatusCode::kUnsupported);
}

TEST_CASE("safetensors round trip of all eight dtypes through a file", "[core][safetensors]") {
  const std::pair<DType, std::vector<int64_t>> specs[] = {
      {DType::kF32, {3, 5}}, {DType::kF16, {7}}, {DType::kBF16, {2, 3, 3}}, {DType::kI8, {5}},
      {DType::kU8, {1, 3}},  {DType::kI32, {3}}, {DType::kI64, {2, 2}},     {DType::kBool, {9}}};
  SafetensorsWriter writer;
  std::vector<std::vector<uint8_t>> payloads;
  uint32_t seed = 1;
  for (const auto& [dtype, shape] : specs) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    payloads.push_back(RandomBytes(static_cast<size_t>(n) * DTypeSize(dtype), seed++));
    if (dtype == DType::kBool)
      for (auto& b : payloads.back()) b &= 1;
    REQUIRE(writer.Add("t_" + std::string(DTypeName(dtype)), dtype, shape, payloads.back()).ok());
  }
  REQUIRE(writer.Add("empty", DType::kF32, {0, 4}, {}).ok());
  writer.SetMetadata("format", "pt");
  writer.SetMetadata("note", "fadelink \"test\"");

  const std::string path = TempPath("all_dtypes.safetensors");
  REQUIRE(writer.Write(path).ok());
  auto opened = SafetensorsFile::Open(path);
  std::filesystem::remove(path);  // the mapping stays valid after unlink
  REQUIRE(opened.ok());
  const SafetensorsFile& file = **opened;

  CHECK(file.tensors().size() == 9);
  CHECK(file.metadata() ==
        std::map<std::string, std::string>{{"format", "pt"}, {"note", "fadelink \"test\""}});
  for (size_t i = 0; i < std::size(specs); ++i) {
    const auto& [dtype, shape] = specs[i];
    const TensorInfo* t = file.Find("t_" + std::string(DTypeName(dtype)));
    REQUIRE(t != nullptr);
    CHECK(t->dtype == dtype);
    CHECK(t->shape == shape);
    CHECK(std::vector<uint8_t>(t->bytes.begin(), t->bytes.end()) == payloads[i]);
    // The writer orders data by element size, so every tensor is aligned in the mapping.
    CHECK(reinterpret_cast<uintptr_t>(t->bytes.data()) % DTypeSize(dtype) == 0);
  }
  const TensorInfo* empty = file.Find("empty");
  REQUIRE(empty != nullptr);
  CHECK(empty->elements() == 0);
  CHECK(empty->bytes.empty());
  CHECK(file.Find("missing") == nullptr);
  // Sorted by name.
  for (size_t i = 1; i < file.tensors().size(); ++i)
    CHECK(file.tensors()[i - 1].name < file.tensors()[i].name);
}

TEST_CASE("safetensors layout matches the format's own writer", "[core][safetensors]") {
  SafetensorsWriter writer;
  const std::vector<uint8_t> b1 = {1, 2}, b4 = {1, 2, 3, 4}, b8 = {1, 2, 3, 4, 5, 6, 7, 8};
  REQUIRE(writer.Add("a_u8", DType::kU8, {2}, b1).ok());
  REQUIRE(writer.Add("b_i64", DType::kI64, {1}, b8).ok());
  REQUIRE(writer.Add("c_f32", DType::kF32, {1}, b4).ok());
  const std::vector<uint8_t> bytes = writer.Serialize();
  uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  CHECK((8 + n) % 8 == 0);
  const std::string header(bytes.begin() + 8, bytes.begin() + 8 + static_cast<long>(n));
  const std::string json = R"({"a_u8":{"data_offsets":[12,14],"dtype":"U8","shape":[2]},)"
                           R"("b_i64":{"data_offsets":[0,8],"dtype":"I64","shape":[1]},)"
                           R"("c_f32":{"data_offsets":[8,12],"dtype":"F32","shape":[1]}})";
  REQUIRE(n >= json.size());
  CHECK(n - json.size() < 8);
  CHECK(header == json + std::string(n - json.size(), ' '));
  CHECK(bytes.size() == 8 + n + 14);
  // Serialising twice gives identical bytes.
  CHECK(writer.Serialize() == bytes);
}

TEST_CASE("safetensors float reads convert F16 and BF16 and check shapes", "[core][safetensors]") {
  const std::vector<float> values = {0.0f, -1.5f, 3.140625f, 65504.0f, 1e-7f, -2.0f};
  SafetensorsWriter writer;
  REQUIRE(writer.AddFloat("f32", {2, 3}, values).ok());
  REQUIRE(writer.AddFloat("f16", {1, 2, 3}, values, DType::kF16).ok());
  REQUIRE(writer.AddFloat("bf16", {6}, values, DType::kBF16).ok());
  const std::vector<int32_t> ints = {1, 2};
  REQUIRE(
      writer.Add("i32", DType::kI32, {2}, {reinterpret_cast<const uint8_t*>(ints.data()), 8}).ok());
  CHECK(writer.AddFloat("bad", {6}, values, DType::kI8).code() == StatusCode::kInvalidArgument);
  const std::vector<uint8_t> bytes = writer.Serialize();
  auto file = SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());

  std::vector<float> out;
  const int64_t shape23[] = {2, 3};
  REQUIRE((*file)->ReadFloat("f32", shape23, &out).ok());
  CHECK(out == values);
  REQUIRE((*file)->ReadFloat("f16", {}, &out).ok());
  for (size_t i = 0; i < values.size(); ++i) CHECK(out[i] == HalfToFloat(FloatToHalf(values[i])));
  REQUIRE((*file)->ReadFloat("bf16", {}, &out).ok());
  for (size_t i = 0; i < values.size(); ++i) CHECK(out[i] == Bf16ToFloat(FloatToBf16(values[i])));

  const int64_t shape6[] = {6};
  Status s = (*file)->ReadFloat("f32", shape6, &out);
  CHECK(s.code() == StatusCode::kShapeMismatch);
  CHECK_THAT(s.message(), Contains("'f32'") && Contains("[2, 3]") && Contains("[6]"));
  CHECK((*file)->ReadFloat("nope", {}, &out).code() == StatusCode::kNotFound);
  s = (*file)->ReadFloat("i32", {}, &out);
  CHECK(s.code() == StatusCode::kUnsupported);
  CHECK_THAT(s.message(), Contains("'i32'"));

  auto t = (*file)->ReadTensor("f16");
  REQUIRE(t.ok());
  CHECK(t->shape() == Shape3{1, 2, 3});
  CHECK(t->at(0, 1, 0) == HalfToFloat(FloatToHalf(65504.0f)));
  t = (*file)->ReadTensor("bf16");
  REQUIRE(t.ok());
  CHECK(t->shape() == Shape3{1, 1, 6});
  CHECK((*file)->ReadTensor("i32").status().code() == StatusCode::kUnsupported);

  auto view = (*file)->ViewFloat("f32");
  REQUIRE(view.ok());
  CHECK(view->data() == reinterpret_cast<const float*>((*file)->Find("f32")->bytes.data()));
  CHECK(std::vector<float>(view->begin(), view->end()) == values);
  CHECK((*file)->ViewFloat("f16").status().code() == StatusCode::kUnsupported);
}

TEST_CASE("safetensors ReadTensor ranks", "[core][safetensors]") {
  SafetensorsWriter writer;
  const std::vector<float> v(12, 1.0f);
  REQUIRE(writer.AddFloat("r4", {1, 3, 2, 2}, v).ok());
  REQUIRE(writer.AddFloat("r4b", {2, 3, 2, 1}, v).ok());
  REQUIRE(writer.AddFloat("r5", {1, 1, 3, 2, 2}, v).ok());
  REQUIRE(writer.AddFloat("r0", {}, std::span<const float>(v.data(), 1)).ok());
  auto file = SafetensorsFile::FromBuffer(writer.Serialize());
  // FromBuffer needs the bytes to outlive the file: keep them.
  const std::vector<uint8_t> bytes = writer.Serialize();
  file = SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  auto t = (*file)->ReadTensor("r4");
  REQUIRE(t.ok());
  CHECK(t->shape() == Shape3{3, 2, 2});
  t = (*file)->ReadTensor("r0");
  REQUIRE(t.ok());
  CHECK(t->shape() == Shape3{1, 1, 1});
  CHECK((*file)->ReadTensor("r4b").status().code() == StatusCode::kShapeMismatch);
  CHECK((*file)->ReadTensor("r5").status().code() == StatusCode::kShapeMismatch);
}

TEST_CASE("safetensors reads F16 data at an odd address", "[core][safetensors]") {
  // One U8 before the F16 tensor puts it at an odd offset (the Python writer never does this).
  const std::string header = R"({"a":{"dtype":"U8","shape":[1],"data_offsets":[0,1]},)"
                             R"("h":{"dtype":"F16","shape":[2],"data_offsets":[1,5]}})";
  std::vector<uint8_t> bytes = RawFile(header + std::string((8 - header.size() % 8) % 8, ' '), 0);
  bytes.push_back(7);
  for (uint16_t h : {uint16_t{0x3c00}, uint16_t{0xc000}}) {  // 1.0, -2.0
    bytes.push_back(static_cast<uint8_t>(h));
    bytes.push_back(static_cast<uint8_t>(h >> 8));
  }
  auto file = SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  std::vector<float> out;
  REQUIRE((*file)->ReadFloat("h", {}, &out).ok());
  CHECK(out == std::vector<float>{1.0f, -2.0f});
}

TEST_CASE("safetensors accepts gaps and empty tensors sharing an offset", "[core][safetensors]") {
  const std::string header = R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                             R"("b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]},)"
                             R"("e1":{"dtype":"F32","shape":[0],"data_offsets":[4,4]},)"
                             R"("e2":{"dtype":"I64","shape":[3,0],"data_offsets":[4,4]}})";
  const auto bytes = RawFile(header, 12);
  auto file = SafetensorsFile::FromBuffer(bytes);
  REQUIRE(file.ok());
  CHECK((*file)->Find("b")->bytes.data() == bytes.data() + 8 + header.size() + 8);
}

struct Malformed {
  const char* what;
  std::vector<uint8_t> bytes;
  StatusCode code;
  const char* names;  // substring the message must contain
};

TEST_CASE("safetensors rejects every malformed header with its code", "[core][safetensors]") {
  const auto entry = [](const char* name, const char* body) {
    return std::string("{\"") + name + "\":" + body + "}";
  };
  const std::vector<Malformed> cases = {
      {"empty file", {}, StatusCode::kTruncated, "0 bytes"},
      {"short length field", {5, 0, 0}, StatusCode::kTruncated, "3 bytes"},
      {"header length past the file", RawFile("{}", 0, 3), StatusCode::kTruncated,
       "header length 3"},
      {"huge header length", RawFile("{}", 16, UINT64_MAX - 1), StatusCode::kTruncated,
       "header length"},
      {"bad JSON", RawFile(R"({"w":{"dtype":)", 0), StatusCode::kParseError, "not valid JSON"},
      {"empty header", RawFile("", 4), StatusCode::kParseError, "not valid JSON"},
      {"trailing garbage", RawFile("{} x", 0), StatusCode::kParseError, "not valid JSON"},
      {"invalid UTF-8", RawFile("{\"\xff\":1}", 0), StatusCode::kParseError, "not valid JSON"},
      {"non-object header", RawFile("[1, 2]", 0), StatusCode::kParseError, "array"},
      {"entry not an object", RawFile(entry("w", "[1]"), 0), StatusCode::kParseError, "'w'"},
      {"missing dtype", RawFile(entry("w", R"({"shape":[1],"data_offsets":[0,4]})"), 4),
       StatusCode::kParseError, "'w': missing string field 'dtype'"},
      {"dtype not a string",
       RawFile(entry("w", R"({"dtype":4,"shape":[1],"data_offsets":[0,4]})"), 4),
       StatusCode::kParseError, "'w'"},
      {"missing shape", RawFile(entry("w", R"({"dtype":"F32","data_offsets":[0,4]})"), 4),
       StatusCode::kParseError, "'w': missing array field 'shape'"},
      {"shape not an array",
       RawFile(entry("w", R"({"dtype":"F32","shape":4,"data_offsets":[0,4]})"), 4),
       StatusCode::kParseError, "'w'"},
      {"fractional dim",
       RawFile(entry("w", R"({"dtype":"F32","shape":[2.5],"data_offsets":[0,4]})"), 4),
       StatusCode::kParseError, "'w'"},
      {"missing data_offsets", RawFile(entry("w", R"({"dtype":"F32","shape":[1]})"), 4),
       StatusCode::kParseError, "'w': missing field 'data_offsets'"},
      {"one data offset",
       RawFile(entry("w", R"({"dtype":"F32","shape":[1],"data_offsets":[0]})"), 4),
       StatusCode::kParseError, "'w'"},
      {"string data offset",
       RawFile(entry("w", R"({"dtype":"F32","shape":[1],"data_offsets":[0,"4"]})"), 4),
       StatusCode::kParseError, "'w'"},
      {"unknown dtype",
       RawFile(entry("w", R"({"dtype":"F64","shape":[1],"data_offsets":[0,8]})"), 8),
       StatusCode::kUnsupported, "'w': unknown dtype 'F64'"},
      {"negative dim",
       RawFile(entry("w", R"({"dtype":"F32","shape":[-1],"data_offsets":[0,4]})"), 4),
       StatusCode::kCorrupt, "'w': negative dimension -1"},
      {"shape product overflow",
       RawFile(entry("w", R"({"dtype":"U8","shape":[4294967296,4294967296],"data_offsets":[0,4]})"),
               4),
       StatusCode::kOutOfRange, "'w'"},
      {"byte count overflow",
       RawFile(entry("w", R"({"dtype":"I64","shape":[2305843009213693952],"data_offsets":[0,4]})"),
               4),
       StatusCode::kOutOfRange, "'w'"},
      {"dim beyond int64",
       RawFile(entry("w", R"({"dtype":"U8","shape":[18446744073709551615],"data_offsets":[0,4]})"),
               4),
       StatusCode::kOutOfRange, "'w'"},
      {"end past the data",
       RawFile(entry("w", R"({"dtype":"F32","shape":[2],"data_offsets":[0,8]})"), 4),
       StatusCode::kOutOfRange, "'w': data offset 8 is outside the data section of 4 bytes"},
      {"begin past the data",
       RawFile(entry("w", R"({"dtype":"F32","shape":[0],"data_offsets":[9,9]})"), 4),
       StatusCode::kOutOfRange, "'w'"},
      {"negative offset",
       RawFile(entry("w", R"({"dtype":"F32","shape":[1],"data_offsets":[-4,0]})"), 4),
       StatusCode::kOutOfRange, "'w'"},
      {"begin > end", RawFile(entry("w", R"({"dtype":"F32","shape":[1],"data_offsets":[8,4]})"), 8),
       StatusCode::kCorrupt, "'w': data_offsets begin 8 > end 4"},
      {"byte count != elements * size",
       RawFile(entry("w", R"({"dtype":"F32","shape":[3],"data_offsets":[0,8]})"), 8),
       StatusCode::kCorrupt, "'w': holds 8 bytes but F32 [3] needs 12"},
      {"overlapping ranges",
       RawFile(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]},)"
               R"("b":{"dtype":"F32","shape":[4],"data_offsets":[12,28]}})",
               28),
       StatusCode::kCorrupt, "'b': byte range overlaps tensor 'a'"},
      {"one range inside another",
       RawFile(R"({"a":{"dtype":"U8","shape":[2],"data_offsets":[4,6]},)"
               R"("b":{"dtype":"U8","shape":[8],"data_offsets":[0,8]}})",
               8),
       StatusCode::kCorrupt, "overlaps"},
      {"duplicate name",
       RawFile(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[0,1]},)"
               R"("w":{"dtype":"U8","shape":[1],"data_offsets":[1,2]}})",
               2),
       StatusCode::kCorrupt, "'w': name appears twice"},
      {"metadata not an object", RawFile(R"({"__metadata__":[1]})", 0), StatusCode::kParseError,
       "__metadata__"},
      {"metadata value not a string", RawFile(R"({"__metadata__":{"k":1}})", 0),
       StatusCode::kParseError, "__metadata__ value of 'k'"},
  };
  for (const Malformed& c : cases) {
    INFO(c.what);
    const Status s = ParseStatus(c.bytes);
    CHECK(s.code() == c.code);
    CHECK_THAT(s.message(), Contains(c.names));
  }
}

TEST_CASE("safetensors Open reports missing files and directories", "[core][safetensors]") {
  auto missing = SafetensorsFile::Open(TempPath("does_not_exist.safetensors"));
  CHECK(missing.status().code() == StatusCode::kNotFound);
  auto dir = SafetensorsFile::Open(std::filesystem::temp_directory_path().string());
  CHECK(dir.status().code() == StatusCode::kIoError);
  // Errors from a file carry its path.
  const std::string path = TempPath("bad.safetensors");
  const auto bytes = RawFile("{", 0);
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    REQUIRE(f != nullptr);
    std::fwrite(bytes.data(), 1, bytes.size(), f);
    std::fclose(f);
  }
  auto bad = SafetensorsFile::Open(path);
  std::filesystem::remove(path);
  CHECK(bad.status().code() == StatusCode::kParseError);
  CHECK_THAT(bad.status().message(), Contains(path));
  SafetensorsWriter writer;
  CHECK(writer.Write("/nonexistent-dir/x.safetensors").code() == StatusCode::kIoError);
}

TEST_CASE("safetensors writer rejects bad tensors", "[core][safetensors]") {
  SafetensorsWriter writer;
  const std::vector<uint8_t> four(4);
  CHECK(writer.Add("w", DType::kF32, {2}, four).code() == StatusCode::kInvalidArgument);
  CHECK(writer.Add("w", DType::kF32, {-1}, four).code() == StatusCode::kInvalidArgument);
  CHECK(writer.Add("", DType::kU8, {4}, four).code() == StatusCode::kInvalidArgument);
  CHECK(writer.Add("__metadata__", DType::kU8, {4}, four).code() == StatusCode::kInvalidArgument);
  CHECK(writer.Add("w", DType::kU8, {int64_t{1} << 40, int64_t{1} << 40}, four).code() ==
        StatusCode::kOutOfRange);
  REQUIRE(writer.Add("w", DType::kU8, {4}, four).ok());
  CHECK(writer.Add("w", DType::kU8, {4}, four).code() == StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fadelink::core
