#include "fadelink/core/npy.h"

#include <algorithm>
#include <bit>
#include <climits>
#include <cstdio>
#include <cstring>
#include <string_view>

#include "fadelink/core/half.h"
#include "file_io.h"

namespace fadelink::core {
namespace {

static_assert(std::endian::native == std::endian::little, "npy '<' data is copied as is");

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;
constexpr size_t kAlignment = 64;     // NumPy pads the header so the data starts 64-byte aligned
constexpr size_t kGrowthDigits = 21;  // numpy.lib.format.GROWTH_AXIS_MAX_DIGITS

struct NpyHeader {
  std::string descr;
  bool fortran_order = false;
  std::vector<int64_t> shape;
};

// Parses the header's Python dict literal: string keys; string, True/False or tuple-of-int values.
class DictParser {
 public:
  explicit DictParser(std::string_view text) : text_(text) {}

  Status Parse(NpyHeader* header) {
    bool seen_descr = false, seen_order = false, seen_shape = false;
    SkipSpace();
    if (!Consume('{')) return Error("expected '{'");
    SkipSpace();
    while (!Consume('}')) {
      std::string key;
      if (!ParseString(&key)) return Error("expected a quoted key");
      SkipSpace();
      if (!Consume(':')) return Error("expected ':' after '" + key + "'");
      SkipSpace();
      bool* seen = nullptr;
      bool ok = false;
      if (key == "descr") {
        seen = &seen_descr;
        ok = ParseString(&header->descr);
      } else if (key == "fortran_order") {
        seen = &seen_order;
        ok = ParseBool(&header->fortran_order);
      } else if (key == "shape") {
        seen = &seen_shape;
        ok = ParseTuple(&header->shape);
      } else {
        return Error("unknown key '" + key + "'");
      }
      if (*seen) return Error("key '" + key + "' appears twice");
      *seen = true;
      if (!ok) return Error("bad value for '" + key + "'");
      SkipSpace();
      if (Consume(',')) {
        SkipSpace();
      } else if (Peek() != '}') {
        return Error("expected ',' or '}'");
      }
    }
    SkipSpace();
    if (pos_ != text_.size()) return Error("text after the dict");
    if (!seen_descr || !seen_order || !seen_shape)
      return Error(std::string("missing key '") +
                   (!seen_descr   ? "descr"
                    : !seen_order ? "fortran_order"
                                  : "shape") +
                   "'");
    return OkStatus();
  }

 private:
  char Peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  bool Consume(char c) {
    if (Peek() != c) return false;
    ++pos_;
    return true;
  }
  void SkipSpace() {
    while (Peek() == ' ' || Peek() == '\n' || Peek() == '\t' || Peek() == '\r') ++pos_;
  }
  Status Error(const std::string& what) const {
    return Status(StatusCode::kParseError,
                  "npy header dict at byte " + std::to_string(pos_) + ": " + what);
  }
  bool ParseString(std::string* out) {
    const char quote = Peek();
    if (quote != '\'' && quote != '"') return false;
    const size_t end = text_.find(quote, pos_ + 1);
    if (end == std::string_view::npos) return false;
    const std::string_view body = text_.substr(pos_ + 1, end - pos_ - 1);
    if (body.find('\\') != std::string_view::npos) return false;  // no escapes in valid headers
    *out = std::string(body);
    pos_ = end + 1;
    return true;
  }
  bool ParseBool(bool* out) {
    for (const auto& [word, value] :
         {std::pair{std::string_view("True"), true}, std::pair{std::string_view("False"), false}}) {
      if (text_.substr(pos_, word.size()) == word) {
        pos_ += word.size();
        *out = value;
        return true;
      }
    }
    return false;
  }
  // "()", "(5,)", "(2, 3)", "(2, 3,)"; Python 2 era files may write "3L".
  bool ParseTuple(std::vector<int64_t>* out) {
    out->clear();
    if (!Consume('(')) return false;
    SkipSpace();
    while (!Consume(')')) {
      if (Peek() < '0' || Peek() > '9') return false;
      int64_t v = 0;
      while (Peek() >= '0' && Peek() <= '9') {
        if (__builtin_mul_overflow(v, int64_t{10}, &v) ||
            __builtin_add_overflow(v, int64_t{Peek() - '0'}, &v))
          return false;
        ++pos_;
      }
      Consume('L');
      out->push_back(v);
      SkipSpace();
      if (Consume(',')) {
        SkipSpace();
      } else if (Peek() != ')') {
        return false;
      }
    }
    return true;
  }

  std::string_view text_;
  size_t pos_ = 0;
};

uint32_t LoadLe(const uint8_t* p, int bytes) {
  uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= uint32_t{p[i]} << (8 * i);
  return v;
}

// Python's repr of the shape tuple: "()", "(5,)", "(2, 3)".
std::string ShapeTuple(std::span<const int64_t> shape) {
  std::string tuple = "(";
  tuple.append(internal::JoinDims(shape)).append(shape.size() == 1 ? ",)" : ")");
  return tuple;
}

}  // namespace

StatusOr<NpyArray> ParseNpy(const uint8_t* bytes, size_t size) {
  if (size > 0 && std::memcmp(bytes, kMagic, std::min(size, kMagicSize)) != 0)
    return Status(StatusCode::kBadMagic, "not an .npy file (no \\x93NUMPY magic)");
  if (size < kMagicSize + 2)
    return Status(StatusCode::kTruncated,
                  "npy file of " + std::to_string(size) + " bytes ends inside the preamble");
  const int major = bytes[6], minor = bytes[7];
  if ((major != 1 && major != 2 && major != 3) || minor != 0)
    return Status(StatusCode::kUnsupportedVersion, "npy format version " + std::to_string(major) +
                                                       "." + std::to_string(minor) +
                                                       " (this build reads 1.0, 2.0 and 3.0)");
  const int length_bytes = major == 1 ? 2 : 4;
  const size_t preamble = kMagicSize + 2 + length_bytes;
  if (size < preamble)
    return Status(StatusCode::kTruncated, "npy file ends inside the header length");
  const size_t header_size = LoadLe(bytes + 8, length_bytes);
  if (header_size > size - preamble)
    return Status(StatusCode::kTruncated, "npy header of " + std::to_string(header_size) +
                                              " bytes runs past the end of the file");

  NpyHeader header;
  FADELINK_RETURN_IF_ERROR(
      DictParser(std::string_view(reinterpret_cast<const char*>(bytes + preamble), header_size))
          .Parse(&header));
  size_t elem_size = 0;
  if (header.descr == "<f4") {
    elem_size = 4;
  } else if (header.descr == "<f2") {
    elem_size = 2;
  } else {
    return Status(StatusCode::kUnsupported,
                  "npy dtype '" + header.descr + "' (this build reads '<f4' and '<f2')");
  }
  if (header.fortran_order)
    return Status(StatusCode::kUnsupported, "npy array in Fortran order (only C order is read)");
  int64_t elements = 0, nbytes = 0;
  if (!internal::ShapeElements(header.shape, &elements) ||
      __builtin_mul_overflow(elements, static_cast<int64_t>(elem_size), &nbytes))
    return Status(StatusCode::kOutOfRange,
                  "npy shape " + internal::ShapeString(header.shape) + " overflows int64 bytes");
  const size_t data_offset = preamble + header_size;
  const size_t data_size = size - data_offset;
  if (static_cast<uint64_t>(nbytes) > data_size)
    return Status(StatusCode::kTruncated, "npy shape " + internal::ShapeString(header.shape) +
                                              " needs " + std::to_string(nbytes) +
                                              " data bytes, file has " + std::to_string(data_size));
  if (static_cast<uint64_t>(nbytes) < data_size)
    return Status(StatusCode::kCorrupt,
                  std::to_string(data_size - nbytes) + " bytes left over after the npy data");

  NpyArray array;
  array.shape = std::move(header.shape);
  array.values.resize(static_cast<size_t>(elements));
  const uint8_t* data = bytes + data_offset;
  if (elem_size == 4) {
    if (nbytes > 0) std::memcpy(array.values.data(), data, static_cast<size_t>(nbytes));
  } else {
    std::vector<uint16_t> halves(static_cast<size_t>(elements));  // the data may be unaligned
    if (nbytes > 0) std::memcpy(halves.data(), data, static_cast<size_t>(nbytes));
    HalfToFloatRow(halves.data(), array.values.data(), halves.size());
  }
  return array;
}

StatusOr<NpyArray> ReadNpy(const std::string& path) {
  FADELINK_ASSIGN_OR_RETURN(auto file, internal::MappedFile::Open(path));
  StatusOr<NpyArray> array = ParseNpy(file->bytes().data(), file->bytes().size());
  if (!array.ok()) return array.status().WithContext(path);
  return array;
}

StatusOr<Tensor> ReadNpyTensor(const std::string& path) {
  FADELINK_ASSIGN_OR_RETURN(NpyArray array, ReadNpy(path));
  std::vector<int64_t> dims = array.shape;
  if (dims.size() == 4 && dims[0] == 1) dims.erase(dims.begin());
  if (dims.size() == 2) dims.insert(dims.begin(), 1);
  if (dims.size() != 3)
    return Status(StatusCode::kShapeMismatch, path + ": npy shape " +
                                                  internal::ShapeString(array.shape) +
                                                  " is neither H x W nor C x H x W");
  for (int64_t d : dims)
    if (d > INT_MAX)
      return Status(StatusCode::kOutOfRange,
                    path + ": npy dimension " + std::to_string(d) + " exceeds INT_MAX");
  Tensor tensor;
  tensor.Resize(
      Shape3{static_cast<int>(dims[0]), static_cast<int>(dims[1]), static_cast<int>(dims[2])});
  std::copy(array.values.begin(), array.values.end(), tensor.data());
  return tensor;
}

namespace {

// The preamble and header of a version 1.0 (2.0 when it outgrows 16 bits) file, NumPy's layout
// byte for byte: spare spaces so the first dim can grow in place, then padding that ends the
// header with '\n' at a multiple of 64 (a full 64 when already aligned).
std::vector<uint8_t> NpyHeaderBytes(std::span<const int64_t> shape, std::string_view descr) {
  // Appended piece by piece (here and in ShapeTuple): GCC 12 warns falsely on `+` chains once
  // they are inlined here (-Wrestrict, PR 105651).
  std::string dict = "{'descr': '";
  dict.append(descr)
      .append("', 'fortran_order': False, 'shape': ")
      .append(ShapeTuple(shape))
      .append(", }");
  if (!shape.empty()) dict.append(kGrowthDigits - std::to_string(shape[0]).size(), ' ');
  const auto header_size_for = [&](size_t preamble) {
    return dict.size() + 1 + kAlignment - (preamble + dict.size() + 1) % kAlignment;
  };
  const size_t preamble =
      header_size_for(kMagicSize + 4) <= 0xffff ? kMagicSize + 4 : kMagicSize + 6;
  const size_t header_size = header_size_for(preamble);
  dict.append(header_size - dict.size() - 1, ' ');
  dict.push_back('\n');
  std::vector<uint8_t> out(preamble + header_size);
  std::memcpy(out.data(), kMagic, kMagicSize);
  out[6] = preamble == kMagicSize + 4 ? 1 : 2;
  out[7] = 0;
  for (size_t i = 0; i < preamble - 8; ++i)
    out[8 + i] = static_cast<uint8_t>(header_size >> (8 * i));
  std::memcpy(out.data() + preamble, dict.data(), dict.size());
  return out;
}

// Elements of `shape`, or kInvalidArgument for a negative dim or an overflowing product.
StatusOr<int64_t> CheckedElements(std::span<const int64_t> shape) {
  int64_t elements = 0;
  if (std::any_of(shape.begin(), shape.end(), [](int64_t d) { return d < 0; }) ||
      !internal::ShapeElements(shape, &elements))
    return Status(StatusCode::kInvalidArgument,
                  "npy shape " + internal::ShapeString(shape) + " is negative or overflows");
  return elements;
}

}  // namespace

StatusOr<std::vector<uint8_t>> SerializeNpy(std::span<const int64_t> shape,
                                            std::span<const float> values, bool as_half) {
  FADELINK_ASSIGN_OR_RETURN(const int64_t elements, CheckedElements(shape));
  if (static_cast<uint64_t>(elements) != values.size())
    return Status(StatusCode::kInvalidArgument, "npy shape " + internal::ShapeString(shape) +
                                                    " does not hold " +
                                                    std::to_string(values.size()) + " values");
  std::vector<uint8_t> out = NpyHeaderBytes(shape, as_half ? "<f2" : "<f4");
  const size_t header = out.size();
  out.resize(header + values.size() * (as_half ? 2 : 4));
  uint8_t* data = out.data() + header;
  if (as_half) {
    std::vector<uint16_t> halves(values.size());
    FloatToHalfRow(values.data(), halves.data(), values.size());
    if (!halves.empty()) std::memcpy(data, halves.data(), halves.size() * 2);
  } else if (!values.empty()) {
    std::memcpy(data, values.data(), values.size_bytes());
  }
  return out;
}

std::string_view NpyDescr(NpyDtype dtype) {
  switch (dtype) {
    case NpyDtype::kFloat16:
      return "<f2";
    case NpyDtype::kFloat32:
      return "<f4";
    case NpyDtype::kFloat64:
      return "<f8";
    case NpyDtype::kUint8:
      return "|u1";
    case NpyDtype::kInt32:
      return "<i4";
  }
  return "";
}

size_t NpyItemSize(NpyDtype dtype) {
  switch (dtype) {
    case NpyDtype::kFloat16:
      return 2;
    case NpyDtype::kFloat32:
      return 4;
    case NpyDtype::kFloat64:
      return 8;
    case NpyDtype::kUint8:
      return 1;
    case NpyDtype::kInt32:
      return 4;
  }
  return 0;
}

StatusOr<std::unique_ptr<NpyStreamWriter>> NpyStreamWriter::Create(const std::string& path,
                                                                   NpyDtype dtype,
                                                                   std::vector<int64_t> shape) {
  FADELINK_ASSIGN_OR_RETURN(const int64_t elements, CheckedElements(shape));
  std::unique_ptr<NpyStreamWriter> writer(new NpyStreamWriter());
  writer->path_ = path;
  writer->expected_bytes_ = static_cast<uint64_t>(elements) * NpyItemSize(dtype);
  FADELINK_ASSIGN_OR_RETURN(writer->file_, AtomicFile::Create(path));
  FADELINK_RETURN_IF_ERROR(writer->file_->Write(NpyHeaderBytes(shape, NpyDescr(dtype))));
  return writer;
}

NpyStreamWriter::~NpyStreamWriter() = default;

Status NpyStreamWriter::Append(std::span<const uint8_t> bytes) {
  if (file_ == nullptr)
    return Status(StatusCode::kFailedPrecondition, path_ + ": writer is closed");
  if (written_ + bytes.size() > expected_bytes_)
    return Status(StatusCode::kOutOfRange, path_ + ": " + std::to_string(written_ + bytes.size()) +
                                               " data bytes exceed the shape's " +
                                               std::to_string(expected_bytes_));
  FADELINK_RETURN_IF_ERROR(file_->Write(bytes));
  written_ += bytes.size();
  return OkStatus();
}

Status NpyStreamWriter::Finish() {
  if (file_ == nullptr)
    return Status(StatusCode::kFailedPrecondition, path_ + ": writer is closed");
  if (written_ != expected_bytes_)
    return Status(StatusCode::kFailedPrecondition, path_ + ": " + std::to_string(written_) +
                                                       " of " + std::to_string(expected_bytes_) +
                                                       " data bytes written");
  const Status s = file_->Commit();
  file_.reset();
  return s;
}

Status WriteNpy(const std::string& path, const std::vector<int64_t>& shape, const float* values,
                bool as_half) {
  FADELINK_ASSIGN_OR_RETURN(const int64_t elements, CheckedElements(shape));
  FADELINK_ASSIGN_OR_RETURN(
      std::vector<uint8_t> bytes,
      SerializeNpy(shape, std::span<const float>(values, static_cast<size_t>(elements)), as_half));
  return WriteFileAtomic(path, bytes);
}

Status WriteNpy(const std::string& path, ConstTensorView tensor, bool as_half) {
  return WriteNpy(path, {tensor.channels(), tensor.height(), tensor.width()}, tensor.data(),
                  as_half);
}

}  // namespace fadelink::core
