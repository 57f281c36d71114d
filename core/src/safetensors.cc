#include "fadelink/core/safetensors.h"

#include <algorithm>
#include <bit>
#include <climits>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>

#include "fadelink/core/file_io.h"
#include "fadelink/core/half.h"
#include "file_io.h"

namespace fadelink::core {
namespace {

static_assert(std::endian::native == std::endian::little,
              "safetensors data is little-endian and is viewed in place");

using Json = nlohmann::json;
constexpr std::string_view kMetadataKey = "__metadata__";
constexpr DType kAllDTypes[] = {DType::kF32, DType::kF16, DType::kBF16, DType::kI8,
                                DType::kU8,  DType::kI32, DType::kI64,  DType::kBool};

Status TensorError(StatusCode code, std::string_view name, const std::string& what) {
  return Status(code, "tensor '" + std::string(name) + "': " + what);
}

// A JSON integer as int64; false when it is not an integer, kOutOfRange-worthy when it does not
// fit (reported through `overflow`).
bool JsonInt(const Json& j, int64_t* value, bool* overflow) {
  *overflow = false;
  if (j.is_number_unsigned()) {
    const uint64_t u = j.get<uint64_t>();
    if (u > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
      *overflow = true;
      return true;
    }
    *value = static_cast<int64_t>(u);
    return true;
  }
  if (j.is_number_integer()) {
    *value = j.get<int64_t>();
    return true;
  }
  return false;
}

// Parses one tensor entry of the header; `data` is the data section.
Status ParseEntry(const std::string& name, const Json& entry, std::span<const uint8_t> data,
                  TensorInfo* info, uint64_t* begin_out) {
  info->name = name;
  if (!entry.is_object())
    return TensorError(StatusCode::kParseError, name,
                       std::string("entry is a JSON ") + entry.type_name() + ", not an object");
  const auto dtype_it = entry.find("dtype");
  if (dtype_it == entry.end() || !dtype_it->is_string())
    return TensorError(StatusCode::kParseError, name, "missing string field 'dtype'");
  StatusOr<DType> dtype = DTypeFromName(dtype_it->get<std::string>());
  if (!dtype.ok()) return TensorError(dtype.status().code(), name, dtype.status().message());
  info->dtype = *dtype;

  const auto shape_it = entry.find("shape");
  if (shape_it == entry.end() || !shape_it->is_array())
    return TensorError(StatusCode::kParseError, name, "missing array field 'shape'");
  for (const Json& dim : *shape_it) {
    int64_t d = 0;
    bool overflow = false;
    if (!JsonInt(dim, &d, &overflow))
      return TensorError(StatusCode::kParseError, name,
                         "shape entry " + dim.dump() + " is not an integer");
    if (overflow)
      return TensorError(StatusCode::kOutOfRange, name,
                         "shape entry " + dim.dump() + " exceeds int64");
    if (d < 0)
      return TensorError(StatusCode::kCorrupt, name, "negative dimension " + std::to_string(d));
    info->shape.push_back(d);
  }
  int64_t elements = 0, nbytes = 0;
  if (!internal::ShapeElements(info->shape, &elements) ||
      __builtin_mul_overflow(elements, static_cast<int64_t>(DTypeSize(info->dtype)), &nbytes))
    return TensorError(StatusCode::kOutOfRange, name,
                       "shape " + internal::ShapeString(info->shape) + " overflows int64 bytes");

  const auto offsets_it = entry.find("data_offsets");
  if (offsets_it == entry.end() || !offsets_it->is_array() || offsets_it->size() != 2)
    return TensorError(StatusCode::kParseError, name, "missing field 'data_offsets' [begin, end]");
  int64_t offsets[2] = {0, 0};
  for (int i = 0; i < 2; ++i) {
    const Json& o = (*offsets_it)[i];
    bool overflow = false;
    if (!JsonInt(o, &offsets[i], &overflow))
      return TensorError(StatusCode::kParseError, name,
                         "data offset " + o.dump() + " is not an integer");
    if (overflow || offsets[i] < 0 || static_cast<uint64_t>(offsets[i]) > data.size())
      return TensorError(StatusCode::kOutOfRange, name,
                         "data offset " + o.dump() + " is outside the data section of " +
                             std::to_string(data.size()) + " bytes");
  }
  const int64_t begin = offsets[0], end = offsets[1];
  if (begin > end)
    return TensorError(
        StatusCode::kCorrupt, name,
        "data_offsets begin " + std::to_string(begin) + " > end " + std::to_string(end));
  if (end - begin != nbytes)
    return TensorError(StatusCode::kCorrupt, name,
                       "holds " + std::to_string(end - begin) + " bytes but " +
                           std::string(DTypeName(info->dtype)) + " " +
                           internal::ShapeString(info->shape) + " needs " + std::to_string(nbytes));
  info->bytes = data.subspan(static_cast<size_t>(begin), static_cast<size_t>(nbytes));
  *begin_out = static_cast<uint64_t>(begin);
  return OkStatus();
}

Status ParseMetadata(const Json& j, std::map<std::string, std::string>* metadata) {
  if (!j.is_object())
    return Status(StatusCode::kParseError,
                  std::string("__metadata__ is a JSON ") + j.type_name() + ", not an object");
  for (const auto& [key, value] : j.items()) {
    if (!value.is_string())
      return Status(StatusCode::kParseError, "__metadata__ value of '" + key + "' is a JSON " +
                                                 value.type_name() + ", not a string");
    (*metadata)[key] = value.get<std::string>();
  }
  return OkStatus();
}

// Converts 16-bit values that may sit at an odd address: the row converters read uint16_t.
void Widen16(std::span<const uint8_t> bytes, float* out,
             void (*convert)(const uint16_t*, float*, size_t)) {
  const size_t n = bytes.size() / 2;
  if (reinterpret_cast<uintptr_t>(bytes.data()) % alignof(uint16_t) == 0) {
    convert(reinterpret_cast<const uint16_t*>(bytes.data()), out, n);
    return;
  }
  std::vector<uint16_t> aligned(n);
  std::memcpy(aligned.data(), bytes.data(), bytes.size());
  convert(aligned.data(), out, n);
}

Status CheckFloat(const TensorInfo& t) {
  if (t.dtype == DType::kF32 || t.dtype == DType::kF16 || t.dtype == DType::kBF16)
    return OkStatus();
  return TensorError(
      StatusCode::kUnsupported, t.name,
      "dtype " + std::string(DTypeName(t.dtype)) + " is not a float type (F32, F16, BF16)");
}

// REQUIRES: CheckFloat(t) is OK and `out` holds t.elements() floats.
void CopyAsFloat(const TensorInfo& t, float* out) {
  if (t.dtype == DType::kF32) {
    if (!t.bytes.empty()) std::memcpy(out, t.bytes.data(), t.bytes.size());
  } else {
    Widen16(t.bytes, out, t.dtype == DType::kF16 ? HalfToFloatRow : Bf16ToFloatRow);
  }
}

}  // namespace

std::string_view DTypeName(DType dtype) {
  switch (dtype) {
    case DType::kF32:
      return "F32";
    case DType::kF16:
      return "F16";
    case DType::kBF16:
      return "BF16";
    case DType::kI8:
      return "I8";
    case DType::kU8:
      return "U8";
    case DType::kI32:
      return "I32";
    case DType::kI64:
      return "I64";
    case DType::kBool:
      return "BOOL";
  }
  return "?";
}

size_t DTypeSize(DType dtype) {
  switch (dtype) {
    case DType::kF32:
    case DType::kI32:
      return 4;
    case DType::kF16:
    case DType::kBF16:
      return 2;
    case DType::kI8:
    case DType::kU8:
    case DType::kBool:
      return 1;
    case DType::kI64:
      return 8;
  }
  return 0;
}

StatusOr<DType> DTypeFromName(std::string_view name) {
  for (DType d : kAllDTypes)
    if (DTypeName(d) == name) return d;
  return Status(StatusCode::kUnsupported,
                "unknown dtype '" + std::string(name) +
                    "' (expected F32, F16, BF16, I8, U8, I32, I64 or BOOL)");
}

int64_t TensorInfo::elements() const {
  int64_t n = 0;
  FADELINK_CHECK(internal::ShapeElements(shape, &n), "tensor shape overflows");
  return n;
}

SafetensorsFile::~SafetensorsFile() = default;

StatusOr<std::unique_ptr<SafetensorsFile>> SafetensorsFile::Open(const std::string& path) {
  FADELINK_ASSIGN_OR_RETURN(auto mapping, internal::MappedFile::Open(path));
  std::unique_ptr<SafetensorsFile> file(new SafetensorsFile());
  FADELINK_RETURN_IF_ERROR(file->Parse(mapping->bytes()).WithContext(path));
  file->mapping_ = std::move(mapping);
  return file;
}

StatusOr<std::unique_ptr<SafetensorsFile>> SafetensorsFile::FromBuffer(
    std::span<const uint8_t> bytes) {
  std::unique_ptr<SafetensorsFile> file(new SafetensorsFile());
  FADELINK_RETURN_IF_ERROR(file->Parse(bytes));
  return file;
}

Status SafetensorsFile::Parse(std::span<const uint8_t> bytes) {
  if (bytes.size() < 8)
    return Status(StatusCode::kTruncated, "file has " + std::to_string(bytes.size()) +
                                              " bytes, fewer than the 8-byte header length");
  uint64_t header_size = 0;
  std::memcpy(&header_size, bytes.data(), 8);
  if (header_size > bytes.size() - 8)
    return Status(StatusCode::kTruncated, "header length " + std::to_string(header_size) +
                                              " exceeds the " + std::to_string(bytes.size() - 8) +
                                              " bytes after the length field");
  const char* text = reinterpret_cast<const char*>(bytes.data() + 8);

  // nlohmann keeps the last of duplicate keys; the callback sees every top-level key.
  std::set<std::string> seen;
  std::string duplicate;
  const auto on_event = [&](int depth, Json::parse_event_t event, Json& parsed) {
    if (depth == 1 && event == Json::parse_event_t::key && duplicate.empty() &&
        !seen.insert(parsed.get<std::string>()).second)
      duplicate = parsed.get<std::string>();
    return true;
  };
  Json header;
  try {
    header = Json::parse(text, text + header_size, on_event);
  } catch (const Json::exception& e) {
    return Status(StatusCode::kParseError, std::string("header is not valid JSON: ") + e.what());
  }
  if (!header.is_object())
    return Status(StatusCode::kParseError,
                  std::string("header is a JSON ") + header.type_name() + ", not an object");
  if (!duplicate.empty())
    return TensorError(StatusCode::kCorrupt, duplicate, "name appears twice in the header");

  const std::span<const uint8_t> data = bytes.subspan(8 + header_size);
  std::vector<uint64_t> begins;
  for (const auto& [name, entry] : header.items()) {
    if (name == kMetadataKey) {
      FADELINK_RETURN_IF_ERROR(ParseMetadata(entry, &metadata_));
      continue;
    }
    TensorInfo info;
    uint64_t begin = 0;
    FADELINK_RETURN_IF_ERROR(ParseEntry(name, entry, data, &info, &begin));
    tensors_.push_back(std::move(info));
    begins.push_back(begin);
  }

  // Overlap check over non-empty ranges sorted by start.
  std::vector<size_t> order;
  for (size_t i = 0; i < tensors_.size(); ++i)
    if (!tensors_[i].bytes.empty()) order.push_back(i);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return begins[a] < begins[b]; });
  for (size_t k = 1; k < order.size(); ++k) {
    const size_t prev = order[k - 1], cur = order[k];
    if (begins[cur] < begins[prev] + tensors_[prev].bytes.size())
      return TensorError(StatusCode::kCorrupt, tensors_[cur].name,
                         "byte range overlaps tensor '" + tensors_[prev].name + "'");
  }
  return OkStatus();
}

const TensorInfo* SafetensorsFile::Find(std::string_view name) const {
  const auto it =
      std::lower_bound(tensors_.begin(), tensors_.end(), name,
                       [](const TensorInfo& t, std::string_view n) { return t.name < n; });
  return it != tensors_.end() && it->name == name ? &*it : nullptr;
}

Status SafetensorsFile::ReadFloat(std::string_view name, std::span<const int64_t> expected_shape,
                                  std::vector<float>* out) const {
  const TensorInfo* t = Find(name);
  if (t == nullptr) return TensorError(StatusCode::kNotFound, name, "not in the file");
  if (!expected_shape.empty() &&
      !std::equal(expected_shape.begin(), expected_shape.end(), t->shape.begin(), t->shape.end()))
    return TensorError(StatusCode::kShapeMismatch, name,
                       "shape " + internal::ShapeString(t->shape) + ", expected " +
                           internal::ShapeString(expected_shape));
  FADELINK_RETURN_IF_ERROR(CheckFloat(*t));
  out->resize(static_cast<size_t>(t->elements()));
  CopyAsFloat(*t, out->data());
  return OkStatus();
}

StatusOr<Tensor> SafetensorsFile::ReadTensor(std::string_view name) const {
  const TensorInfo* t = Find(name);
  if (t == nullptr) return TensorError(StatusCode::kNotFound, name, "not in the file");
  FADELINK_RETURN_IF_ERROR(CheckFloat(*t));
  std::vector<int64_t> dims = t->shape;
  if (dims.size() == 4 && dims[0] == 1) dims.erase(dims.begin());
  if (dims.size() > 3)
    return TensorError(StatusCode::kShapeMismatch, name,
                       "shape " + internal::ShapeString(t->shape) + " is not C x H x W");
  while (dims.size() < 3) dims.insert(dims.begin(), 1);
  for (int64_t d : dims)
    if (d > INT_MAX)
      return TensorError(StatusCode::kOutOfRange, name,
                         "dimension " + std::to_string(d) + " exceeds INT_MAX");
  Tensor tensor;
  tensor.Resize(
      Shape3{static_cast<int>(dims[0]), static_cast<int>(dims[1]), static_cast<int>(dims[2])});
  CopyAsFloat(*t, tensor.data());
  return tensor;
}

StatusOr<std::span<const float>> SafetensorsFile::ViewFloat(std::string_view name) const {
  const TensorInfo* t = Find(name);
  if (t == nullptr) return TensorError(StatusCode::kNotFound, name, "not in the file");
  if (t->dtype != DType::kF32)
    return TensorError(StatusCode::kUnsupported, name,
                       "dtype " + std::string(DTypeName(t->dtype)) + " cannot be viewed as F32");
  if (reinterpret_cast<uintptr_t>(t->bytes.data()) % alignof(float) != 0)
    return TensorError(StatusCode::kFailedPrecondition, name, "data is not 4-byte aligned");
  return std::span<const float>(reinterpret_cast<const float*>(t->bytes.data()),
                                t->bytes.size() / sizeof(float));
}

Status SafetensorsWriter::Add(std::string name, DType dtype, std::vector<int64_t> shape,
                              std::span<const uint8_t> bytes) {
  if (name.empty() || name == kMetadataKey)
    return Status(StatusCode::kInvalidArgument, "tensor name '" + name + "' is reserved or empty");
  if (entries_.count(name) != 0)
    return TensorError(StatusCode::kInvalidArgument, name, "added twice");
  for (int64_t d : shape)
    if (d < 0) return TensorError(StatusCode::kInvalidArgument, name, "negative dimension");
  int64_t elements = 0, nbytes = 0;
  if (!internal::ShapeElements(shape, &elements) ||
      __builtin_mul_overflow(elements, static_cast<int64_t>(DTypeSize(dtype)), &nbytes))
    return TensorError(StatusCode::kOutOfRange, name, "shape product overflows");
  if (static_cast<uint64_t>(nbytes) != bytes.size())
    return TensorError(StatusCode::kInvalidArgument, name,
                       std::to_string(bytes.size()) + " bytes given, " +
                           std::string(DTypeName(dtype)) + " " + internal::ShapeString(shape) +
                           " needs " + std::to_string(nbytes));
  entries_.emplace(std::move(name), Entry{dtype, std::move(shape),
                                          std::vector<uint8_t>(bytes.begin(), bytes.end())});
  return OkStatus();
}

Status SafetensorsWriter::AddFloat(std::string name, std::vector<int64_t> shape,
                                   std::span<const float> values, DType dtype) {
  const auto* raw = reinterpret_cast<const uint8_t*>(values.data());
  if (dtype == DType::kF32)
    return Add(std::move(name), dtype, std::move(shape), {raw, values.size_bytes()});
  if (dtype != DType::kF16 && dtype != DType::kBF16)
    return TensorError(StatusCode::kInvalidArgument, name,
                       "AddFloat stores F32, F16 or BF16, not " + std::string(DTypeName(dtype)));
  std::vector<uint16_t> narrow(values.size());
  (dtype == DType::kF16 ? FloatToHalfRow : FloatToBf16Row)(values.data(), narrow.data(),
                                                           values.size());
  return Add(std::move(name), dtype, std::move(shape),
             {reinterpret_cast<const uint8_t*>(narrow.data()), narrow.size() * 2});
}

void SafetensorsWriter::SetMetadata(std::string key, std::string value) {
  metadata_[std::move(key)] = std::move(value);
}

std::vector<uint8_t> SafetensorsWriter::Serialize() const {
  std::vector<const std::pair<const std::string, Entry>*> order;
  for (const auto& e : entries_) order.push_back(&e);
  std::stable_sort(order.begin(), order.end(), [](const auto* a, const auto* b) {
    return DTypeSize(a->second.dtype) > DTypeSize(b->second.dtype);
  });
  Json header = Json::object();
  if (!metadata_.empty()) header[std::string(kMetadataKey)] = metadata_;
  uint64_t offset = 0;
  for (const auto* e : order) {
    const uint64_t end = offset + e->second.bytes.size();
    header[e->first] = {{"dtype", std::string(DTypeName(e->second.dtype))},
                        {"shape", e->second.shape},
                        {"data_offsets", {offset, end}}};
    offset = end;
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');  // data section starts 8-byte aligned

  std::vector<uint8_t> out(8 + text.size());
  const uint64_t header_size = text.size();
  std::memcpy(out.data(), &header_size, 8);
  std::memcpy(out.data() + 8, text.data(), text.size());
  out.reserve(out.size() + offset);
  for (const auto* e : order) out.insert(out.end(), e->second.bytes.begin(), e->second.bytes.end());
  return out;
}

Status SafetensorsWriter::Write(const std::string& path) const {
  return WriteFileAtomic(path, Serialize());
}

}  // namespace fadelink::core
