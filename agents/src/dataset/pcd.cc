#include "fadelink/agents/dataset/pcd.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace fadelink::agents {
namespace {

constexpr size_t kMaxPoints = size_t{1} << 26;  // 64 M points: far above any LiDAR sweep

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  size_t offset = 0;  // bytes into a binary point
  size_t column = 0;  // first token of an ASCII line
};

Status Error(StatusCode code, const std::string& name, size_t line, const std::string& what) {
  return Status(code, name + ":" + std::to_string(line) + ": " + what);
}

std::vector<std::string_view> Tokens(std::string_view line) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

bool ParseInt(std::string_view t, long long* v) {
  const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

// A number as a double; "nan" / "inf" (any case) accepted, since organised clouds use them.
bool ParseDouble(std::string_view t, double* v) {
  if (t.empty()) return false;
  const char* b = t.data() + (t[0] == '+' ? 1 : 0);
  const auto r = std::from_chars(b, t.data() + t.size(), *v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

// An ASCII value of a field as the 32 bits a binary file would hold (for packed rgb), or as a
// number. `bits` is set for 4-byte fields.
bool AsciiValue(std::string_view t, const Field& f, double* number, uint32_t* bits) {
  if (f.type == 'F') {
    if (!ParseDouble(t, number)) return false;
    *bits = std::bit_cast<uint32_t>(static_cast<float>(*number));
    return true;
  }
  long long v = 0;
  if (!ParseInt(t, &v)) return false;
  *number = static_cast<double>(v);
  *bits = static_cast<uint32_t>(v);
  return true;
}

// A binary value (little-endian, as every PCD writer on x86 leaves it).
double BinaryValue(const char* p, const Field& f, uint32_t* bits) {
  uint64_t raw = 0;
  std::memcpy(&raw, p, static_cast<size_t>(f.size));
  *bits = static_cast<uint32_t>(raw);
  switch (f.type) {
    case 'F':
      return f.size == 4 ? std::bit_cast<float>(static_cast<uint32_t>(raw))
                         : std::bit_cast<double>(raw);
    case 'U':
      return static_cast<double>(raw);
    default: {  // 'I': sign-extend
      const int shift = 64 - 8 * f.size;
      return static_cast<double>(static_cast<int64_t>(raw << shift) >> shift);
    }
  }
}

float RedOf(uint32_t bits) { return static_cast<float>((bits >> 16) & 0xFF) / 255.0f; }

}  // namespace

float PackIntensity(float intensity) {
  const float c = std::isfinite(intensity) ? std::clamp(intensity, 0.0f, 1.0f) : 0.0f;
  const uint32_t red = static_cast<uint32_t>(static_cast<int>(c * 255.0));
  return std::bit_cast<float>(red << 16);
}

float UnpackIntensity(float rgb) { return RedOf(std::bit_cast<uint32_t>(rgb)); }

void AppendPcdAscii(std::span<const float> xyz, std::span<const float> intensity,
                    std::string* out) {
  const size_t n = xyz.size() / 3;
  char line[192];
  std::snprintf(line, sizeof line,
                "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\n"
                "SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH %zu\nHEIGHT 1\n",
                n);
  out->append(line);
  std::snprintf(line, sizeof line, "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS %zu\nDATA ascii\n", n);
  out->append(line);
  out->reserve(out->size() + n * 48);
  for (size_t i = 0; i < n; ++i) {
    const float rgb = PackIntensity(intensity.empty() ? 0.0f : intensity[i]);
    const int len = std::snprintf(line, sizeof line, "%.10g %.10g %.10g %.10g\n", xyz[3 * i],
                                  xyz[3 * i + 1], xyz[3 * i + 2], rgb);
    out->append(line, static_cast<size_t>(len));
  }
}

Status ParsePcd(std::string_view bytes, const std::string& name, PcdPoints* out) {
  out->xyz.clear();
  out->intensity.clear();
  out->has_intensity = false;
  out->dropped = 0;
  std::vector<Field> fields;
  long long points = -1, width = -1, height = 1;
  std::string data;
  size_t pos = 0, line_no = 0;
  bool any_header = false;
  // The header: keyword lines up to and including DATA.
  while (data.empty()) {
    if (pos >= bytes.size())
      return Error(any_header ? StatusCode::kTruncated : StatusCode::kBadMagic, name, line_no + 1,
                   any_header ? "the header ends before its DATA line" : "not a PCD file");
    const size_t end = std::min(bytes.find('\n', pos), bytes.size());
    const std::string_view line = bytes.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    const auto t = Tokens(line);
    if (t.empty() || t[0][0] == '#') continue;
    const std::string_view key = t[0];
    const auto per_field = [&](auto set) -> Status {
      if (key != "FIELDS" && t.size() - 1 != fields.size())
        return Error(StatusCode::kParseError, name, line_no,
                     std::string(key) + " has " + std::to_string(t.size() - 1) + " values for " +
                         std::to_string(fields.size()) + " fields");
      for (size_t i = 1; i < t.size(); ++i) FADELINK_RETURN_IF_ERROR(set(i - 1, t[i]));
      return OkStatus();
    };
    const auto integer = [&](std::string_view v, long long lo, long long hi,
                             long long* out_v) -> Status {
      if (!ParseInt(v, out_v) || *out_v < lo || *out_v > hi)
        return Error(StatusCode::kParseError, name, line_no,
                     std::string(key) + " value '" + std::string(v) + "' is not an integer in " +
                         std::to_string(lo) + ".." + std::to_string(hi));
      return OkStatus();
    };
    if (key == "VERSION" || key == "VIEWPOINT") {
      any_header = true;
    } else if (key == "FIELDS") {
      any_header = true;
      if (t.size() < 2) return Error(StatusCode::kParseError, name, line_no, "FIELDS is empty");
      fields.assign(t.size() - 1, Field{});
      FADELINK_RETURN_IF_ERROR(per_field([&](size_t i, std::string_view v) {
        fields[i].name = std::string(v);
        return OkStatus();
      }));
    } else if (key == "SIZE" || key == "COUNT") {
      if (fields.empty())
        return Error(StatusCode::kParseError, name, line_no, std::string(key) + " before FIELDS");
      FADELINK_RETURN_IF_ERROR(per_field([&](size_t i, std::string_view v) -> Status {
        long long n = 0;
        FADELINK_RETURN_IF_ERROR(integer(v, 1, key == "SIZE" ? 8 : 1 << 20, &n));
        (key == "SIZE" ? fields[i].size : fields[i].count) = static_cast<int>(n);
        return OkStatus();
      }));
    } else if (key == "TYPE") {
      if (fields.empty())
        return Error(StatusCode::kParseError, name, line_no, "TYPE before FIELDS");
      FADELINK_RETURN_IF_ERROR(per_field([&](size_t i, std::string_view v) -> Status {
        if (v.size() != 1 || (v[0] != 'F' && v[0] != 'U' && v[0] != 'I'))
          return Error(StatusCode::kParseError, name, line_no,
                       "TYPE '" + std::string(v) + "' is not F, U or I");
        fields[i].type = v[0];
        return OkStatus();
      }));
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      if (t.size() != 2)
        return Error(StatusCode::kParseError, name, line_no, std::string(key) + " needs one value");
      FADELINK_RETURN_IF_ERROR(integer(t[1], 0, static_cast<long long>(kMaxPoints),
                                       key == "WIDTH"    ? &width
                                       : key == "HEIGHT" ? &height
                                                         : &points));
    } else if (key == "DATA") {
      if (t.size() != 2)
        return Error(StatusCode::kParseError, name, line_no, "DATA needs one value");
      data = std::string(t[1]);
    } else {
      return Error(
          any_header ? StatusCode::kParseError : StatusCode::kBadMagic, name, line_no,
          any_header ? "unknown header line '" + std::string(key) + "'" : "not a PCD file");
    }
  }
  if (fields.empty()) return Error(StatusCode::kParseError, name, line_no, "no FIELDS line");
  if (points < 0) points = width < 0 ? -1 : width * height;
  if (points < 0) return Error(StatusCode::kParseError, name, line_no, "no POINTS or WIDTH line");
  if (width >= 0 && width * height != points)
    return Error(StatusCode::kParseError, name, line_no,
                 "WIDTH x HEIGHT = " + std::to_string(width * height) + " but POINTS " +
                     std::to_string(points));
  // Where each field sits; x, y, z and an intensity source.
  int ix = -1, iy = -1, iz = -1, ii = -1;
  bool packed = false;
  size_t point_bytes = 0, columns = 0;
  for (size_t i = 0; i < fields.size(); ++i) {
    Field& f = fields[i];
    if (f.type == 'F' && f.size != 4 && f.size != 8)
      return Error(StatusCode::kParseError, name, line_no,
                   "field " + f.name + ": a float of " + std::to_string(f.size) + " bytes");
    if (f.type != 'F' && f.size != 1 && f.size != 2 && f.size != 4 && f.size != 8)
      return Error(StatusCode::kParseError, name, line_no,
                   "field " + f.name + ": an integer of " + std::to_string(f.size) + " bytes");
    f.offset = point_bytes;
    f.column = columns;
    point_bytes += static_cast<size_t>(f.size) * f.count;
    columns += static_cast<size_t>(f.count);
    const int idx = static_cast<int>(i);
    if (f.count != 1) continue;
    if (f.name == "x" && f.type == 'F') ix = idx;
    if (f.name == "y" && f.type == 'F') iy = idx;
    if (f.name == "z" && f.type == 'F') iz = idx;
    if (f.name == "intensity") {
      ii = idx;
      packed = false;
    } else if (ii < 0 && (f.name == "rgb" || f.name == "rgba") && f.size == 4) {
      ii = idx;
      packed = true;
    }
  }
  if (ix < 0 || iy < 0 || iz < 0)
    return Error(StatusCode::kUnsupported, name, line_no,
                 "the fields need float x, y and z (count 1)");
  const size_t n = static_cast<size_t>(points);
  out->has_intensity = ii >= 0;
  const auto add = [&](double x, double y, double z, double number, uint32_t bits) {
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      ++out->dropped;
      return;
    }
    out->xyz.insert(out->xyz.end(),
                    {static_cast<float>(x), static_cast<float>(y), static_cast<float>(z)});
    out->intensity.push_back(ii < 0 ? 0.0f : packed ? RedOf(bits) : static_cast<float>(number));
  };
  if (data == "binary") {
    const std::string_view body = bytes.substr(std::min(pos, bytes.size()));
    if (point_bytes == 0 || body.size() / point_bytes < n)
      return Error(StatusCode::kTruncated, name, line_no,
                   "binary data holds " +
                       std::to_string(point_bytes ? body.size() / point_bytes : 0) + " of " +
                       std::to_string(n) + " points");
    out->xyz.reserve(3 * n);
    out->intensity.reserve(n);
    for (size_t p = 0; p < n; ++p) {
      const char* at = body.data() + p * point_bytes;
      uint32_t bits = 0, unused = 0;
      const double x = BinaryValue(at + fields[ix].offset, fields[ix], &unused);
      const double y = BinaryValue(at + fields[iy].offset, fields[iy], &unused);
      const double z = BinaryValue(at + fields[iz].offset, fields[iz], &unused);
      const double v = ii < 0 ? 0 : BinaryValue(at + fields[ii].offset, fields[ii], &bits);
      add(x, y, z, v, bits);
    }
    return OkStatus();
  }
  if (data == "binary_compressed")
    return Error(
        StatusCode::kUnsupported, name, line_no,
        "DATA binary_compressed is not supported (convert it with pcl_convert_pcd_ascii_binary)");
  if (data != "ascii")
    return Error(StatusCode::kParseError, name, line_no,
                 "DATA '" + data + "' is not ascii or binary");
  out->xyz.reserve(3 * std::min(n, bytes.size() / 8));
  size_t read = 0;
  while (read < n) {
    if (pos >= bytes.size())
      return Error(
          StatusCode::kTruncated, name, line_no,
          "the data ends after " + std::to_string(read) + " of " + std::to_string(n) + " points");
    const size_t end = std::min(bytes.find('\n', pos), bytes.size());
    const std::string_view line = bytes.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    const auto t = Tokens(line);
    if (t.empty()) continue;
    if (t.size() != columns)
      return Error(
          StatusCode::kParseError, name, line_no,
          std::to_string(t.size()) + " values, the fields need " + std::to_string(columns));
    double v[4] = {0, 0, 0, 0};
    uint32_t bits = 0;
    const int which[4] = {ix, iy, iz, ii};
    for (int k = 0; k < 4; ++k) {
      if (which[k] < 0) continue;
      const Field& f = fields[which[k]];
      uint32_t b = 0;
      if (!AsciiValue(t[f.column], f, &v[k], &b))
        return Error(StatusCode::kParseError, name, line_no,
                     "field " + f.name + ": '" + std::string(t[f.column]) + "' is not a number");
      if (k == 3) bits = b;
    }
    add(v[0], v[1], v[2], v[3], bits);
    ++read;
  }
  return OkStatus();
}

Status ReadPcdFile(const std::string& path, PcdPoints* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kNotFound, "cannot open '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Status(StatusCode::kIoError, "cannot read '" + path + "'");
  return ParsePcd(ss.view(), path, out);
}

}  // namespace fadelink::agents
