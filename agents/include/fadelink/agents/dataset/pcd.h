// PCD point clouds as the OPV2V family ships them.
//
// Written: ASCII PCD v0.7 as open3d writes it for OpenCDA's data dumper (write_ascii=True):
//   # .PCD v0.7 - Point Cloud Data file format
//   VERSION 0.7 / FIELDS x y z rgb / SIZE 4 4 4 4 / TYPE F F F F / COUNT 1 1 1 1
//   WIDTH n / HEIGHT 1 / VIEWPOINT 0 0 0 1 0 0 0 / POINTS n / DATA ascii
// then one "x y z rgb" line per point, each value "%.10g". rgb is the float whose bits are
// 0x00RRGGBB; OpenCDA stores the LiDAR intensity as the red channel (colours (i, 0, 0)) and
// OpenCOOD reads it back as open3d's colors[:, 0] = RR / 255, so the intensity survives as 8 bits
// (RR = int(i * 255), truncated as open3d does).
//
// Read: ASCII or binary PCD (V2V4Real and OPV2V-H ship binary) whose fields include x, y, z
// (F, 4 or 8 bytes) and optionally intensity (any numeric type, taken as is) or rgb / rgba
// (packed, the red channel / 255). Points with a non-finite coordinate are dropped (organised
// clouds mark missing returns with NaN). binary_compressed is kUnsupported.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fadelink/core/status.h"

namespace fadelink::agents {

struct PcdPoints {
  std::vector<float> xyz;        // 3 per point
  std::vector<float> intensity;  // 1 per point (0 when the file has none)
  bool has_intensity = false;
  size_t dropped = 0;  // points with a non-finite coordinate
  size_t size() const { return xyz.size() / 3; }
};

// Parses PCD bytes; errors name `name` and the line (ASCII) or point (binary): kBadMagic for
// no PCD header, kParseError for a malformed header or value, kTruncated when the data ends
// before POINTS points, kUnsupported for binary_compressed or fields without x, y and z.
Status ParsePcd(std::string_view bytes, const std::string& name, PcdPoints* out);
Status ReadPcdFile(const std::string& path, PcdPoints* out);

// Appends the ASCII PCD of `xyz` (3 per point) with `intensity` (one per point, clamped to
// [0, 1]; empty: 0) to `out`.
void AppendPcdAscii(std::span<const float> xyz, std::span<const float> intensity, std::string* out);

// The packed rgb float of an intensity in [0, 1] (red channel), and back.
float PackIntensity(float intensity);
float UnpackIntensity(float rgb);

}  // namespace fadelink::agents
