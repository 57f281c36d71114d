// Naive reference implementations and random inputs shared by the core op, compressor and
// parity tests: explicit loops in double, no Eigen products, so they check the fast paths.
#pragma once

#include <algorithm>
#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <random>

#include "fadelink/core/ops.h"

namespace fadelink::core::testing {

// A planar pairwise transform (yaw in degrees, translation in metres) as a row-major 4x4.
inline std::array<float, 16> Transform(double yaw_deg, double tx, double ty) {
  const double yaw = yaw_deg * std::numbers::pi / 180.0;
  std::array<float, 16> m{};
  m[0] = static_cast<float>(std::cos(yaw)), m[1] = static_cast<float>(-std::sin(yaw));
  m[4] = static_cast<float>(std::sin(yaw)), m[5] = static_cast<float>(std::cos(yaw));
  m[10] = m[15] = 1.0f;
  m[3] = static_cast<float>(tx), m[7] = static_cast<float>(ty);
  return m;
}

inline Tensor RandomTensor(Shape3 shape, std::mt19937& rng) {
  std::normal_distribution<float> normal(0.0f, 1.0f);
  Tensor t(shape);
  for (int64_t i = 0; i < t.size(); ++i) t.data()[i] = normal(rng);
  return t;
}

inline ConvWeights RandomConv(int c_out, int c_in, int k, bool bias, std::mt19937& rng) {
  std::normal_distribution<float> normal(0.0f, 0.3f);
  ConvWeights w;
  w.kernel = k;
  w.weight.resize(c_out, c_in * k * k);
  for (int64_t i = 0; i < w.weight.size(); ++i) w.weight.data()[i] = normal(rng);
  if (bias) {
    w.bias.resize(c_out);
    for (int i = 0; i < c_out; ++i) w.bias[i] = normal(rng);
  }
  return w;
}

// Naive k x k convolution, zero padding k / 2, explicit loops in double.
inline Tensor ReferenceConv(const Tensor& in, const ConvWeights& w, int stride) {
  const int k = w.kernel, pad = k / 2;
  const int c_in = in.channels(), h = in.height(), wd = in.width();
  const int h_out = (h + 2 * pad - k) / stride + 1, w_out = (wd + 2 * pad - k) / stride + 1;
  Tensor out(w.out_channels(), h_out, w_out);
  for (int o = 0; o < w.out_channels(); ++o) {
    for (int y = 0; y < h_out; ++y) {
      for (int x = 0; x < w_out; ++x) {
        double sum = w.bias.size() ? w.bias[o] : 0.0;
        for (int c = 0; c < c_in; ++c) {
          for (int ky = 0; ky < k; ++ky) {
            for (int kx = 0; kx < k; ++kx) {
              const int yi = y * stride + ky - pad, xi = x * stride + kx - pad;
              if (yi < 0 || yi >= h || xi < 0 || xi >= wd) continue;
              sum += double{w.weight(o, (c * k + ky) * k + kx)} * in.at(c, yi, xi);
            }
          }
        }
        out.at(o, y, x) = static_cast<float>(sum);
      }
    }
  }
  return out;
}

inline BatchNormParams RandomBatchNorm(int channels, float eps, std::mt19937& rng) {
  std::uniform_real_distribution<float> uniform(0.2f, 2.0f);
  BatchNormParams bn;
  bn.eps = eps;
  bn.gamma.resize(channels), bn.beta.resize(channels), bn.mean.resize(channels),
      bn.var.resize(channels);
  for (int i = 0; i < channels; ++i) {
    bn.gamma[i] = uniform(rng), bn.beta[i] = uniform(rng) - 1.0f;
    bn.mean[i] = uniform(rng) - 1.0f, bn.var[i] = uniform(rng);
  }
  return bn;
}

// Inference BatchNorm2d in place, then ReLU when `relu`.
inline void ReferenceBatchNorm(const BatchNormParams& bn, bool relu, Tensor* t) {
  for (int o = 0; o < t->channels(); ++o) {
    for (int64_t i = 0; i < t->shape().cells(); ++i) {
      float& v = t->channel_data(o)[i];
      const double y =
          (double{v} - bn.mean[o]) / std::sqrt(double{bn.var[o]} + bn.eps) * bn.gamma[o] +
          bn.beta[o];
      v = static_cast<float>(relu ? std::max(0.0, y) : y);
    }
  }
}

// max |a - b| / max(|b|, 1): relative for large values, absolute near zero.
inline double MaxError(const float* a, const float* b, int64_t n) {
  double worst = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    worst = std::max(worst, std::abs(double{a[i]} - b[i]) / std::max(1.0, std::abs(double{b[i]})));
  }
  return worst;
}
inline double MaxError(const Tensor& a, const Tensor& b) {
  REQUIRE(a.shape() == b.shape());
  return MaxError(a.data(), b.data(), a.size());
}

}  // namespace fadelink::core::testing
