// Helpers of the model parity tests: open a golden file written by
// tests/python/make_golden_model.py, read its tensors, compare with a relative metric, and
// build a copy of a file with one weight perturbed.
#pragma once

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "fadelink/core/safetensors.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core::testing {

// Max relative fp32 error accepted against PyTorch.
inline constexpr double kGoldenTolerance = 1e-5;

inline std::string GoldenPath(const std::string& leaf) {
  return std::string(FADELINK_TESTDATA_DIR) + "/model/" + leaf;
}

inline std::unique_ptr<SafetensorsFile> OpenGolden(const std::string& leaf) {
  auto file = SafetensorsFile::Open(GoldenPath(leaf));
  INFO(file.status().ToString());
  REQUIRE(file.ok());
  return std::move(file).value();
}

inline Tensor ReadGolden(const SafetensorsFile& file, const std::string& name) {
  auto t = file.ReadTensor(name);
  INFO(name << ": " << t.status().ToString());
  REQUIRE(t.ok());
  return std::move(t).value();
}

inline std::vector<float> ReadValues(const SafetensorsFile& file, const std::string& name) {
  std::vector<float> v;
  const Status s = file.ReadFloat(name, {}, &v);
  INFO(name << ": " << s.ToString());
  REQUIRE(s.ok());
  return v;
}

inline std::vector<int32_t> ReadInt32(const SafetensorsFile& file, const std::string& name) {
  const TensorInfo* info = file.Find(name);
  INFO(name);
  REQUIRE(info != nullptr);
  REQUIRE(info->dtype == DType::kI32);
  std::vector<int32_t> v(info->elements());
  std::memcpy(v.data(), info->bytes.data(), v.size() * sizeof(int32_t));
  return v;
}

// max |a - b| / max |b| (b is the reference), guarded against an all-zero reference.
inline double MaxRelativeError(const float* a, const float* b, int64_t n) {
  double diff = 0.0, scale = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    diff = std::max(diff, std::fabs(double{a[i]} - double{b[i]}));
    scale = std::max(scale, std::fabs(double{b[i]}));
  }
  return diff / std::max(scale, 1e-30);
}
inline double MaxRelativeError(ConstTensorView a, ConstTensorView b) {
  REQUIRE(a.shape() == b.shape());
  return MaxRelativeError(a.data(), b.data(), a.size());
}

// The bytes of a golden file with element `index` of F32 tensor `name` multiplied by `factor`.
inline std::vector<uint8_t> PerturbedCopy(const std::string& leaf, const std::string& name,
                                          int64_t index, float factor) {
  std::ifstream in(GoldenPath(leaf), std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
  auto view = SafetensorsFile::FromBuffer(bytes);
  REQUIRE(view.ok());
  const TensorInfo* info = (*view)->Find(name);
  REQUIRE(info != nullptr);
  REQUIRE(info->dtype == DType::kF32);
  REQUIRE(index < info->elements());
  const size_t offset = static_cast<size_t>(info->bytes.data() - bytes.data()) + index * 4;
  float v;
  std::memcpy(&v, bytes.data() + offset, 4);
  v *= factor;
  std::memcpy(bytes.data() + offset, &v, 4);
  return bytes;
}

}  // namespace fadelink::core::testing
