// Deterministic synthetic inputs for the codec tests: a small grid and feature / confidence /
// density maps from a fixed LCG, so every run (and every golden regeneration) sees the same data.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/bev_grid.h"
#include "fadelink/core/box.h"
#include "fadelink/core/tensor.h"

namespace fadelink::codec::testing {

// A sensor-centred grid of w x h cells of 1.6 m.
inline core::BevGrid SmallGrid(int h, int w) {
  core::BevGrid g;
  g.x_min = -0.8f * w;
  g.x_max = 0.8f * w;
  g.y_min = -0.8f * h;
  g.y_max = 0.8f * h;
  return g;
}

class Lcg {
 public:
  explicit Lcg(uint64_t seed) : state_(seed * 6364136223846793005ull + 1442695040888963407ull) {}
  uint32_t Next() {
    state_ = state_ * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<uint32_t>(state_ >> 33);
  }
  // Next() has 31 random bits; the top 24 make a float in [0, 1).
  float Uniform() { return static_cast<float>(Next() >> 7) * (1.0f / 16777216.0f); }

 private:
  uint64_t state_;
};

struct Maps {
  core::Tensor features, confidence, density, receiver_confidence, receiver_density;
  EncodeInput input() const {
    return {features, confidence, density, receiver_confidence, receiver_density};
  }
};

// Features in [-2, 2), confidence in [0, 1), density integer points 0..19.
inline Maps MakeMaps(int c, int h, int w, uint64_t seed = 1) {
  Lcg rng(seed);
  Maps m;
  m.features = core::Tensor(c, h, w);
  m.confidence = core::Tensor(1, h, w);
  m.density = core::Tensor(1, h, w);
  m.receiver_confidence = core::Tensor(1, h, w);
  m.receiver_density = core::Tensor(1, h, w);
  for (int64_t i = 0; i < m.features.size(); ++i)
    m.features.data()[i] = 4.0f * rng.Uniform() - 2.0f;
  for (int64_t i = 0; i < int64_t{h} * w; ++i) {
    m.confidence.data()[i] = rng.Uniform();
    m.density.data()[i] = static_cast<float>(rng.Next() % 20);
    m.receiver_confidence.data()[i] = rng.Uniform();
    m.receiver_density.data()[i] = static_cast<float>(rng.Next() % 8);
  }
  return m;
}

inline MessageMeta MakeMeta(int h, int w) {
  MessageMeta meta;
  meta.sender = 7;
  meta.sequence = 42;
  meta.stamp_ns = 1'700'000'000'123'456'789;
  meta.pose = {0.f, -1.f, 0.f, 10.5f, 1.f, 0.f, 0.f, -3.25f,
               0.f, 0.f,  1.f, 1.5f,  0.f, 0.f, 0.f, 1.f};
  meta.grid = SmallGrid(h, w);
  return meta;
}

// Boxes of cars to trucks on a 280 x 76 m road, yaw beyond +-pi (the object list wraps it),
// scores in [0, 1).
inline std::vector<core::Box3d> RandomBoxes(int n, uint64_t seed) {
  Lcg rng(seed);
  std::vector<core::Box3d> boxes(n);
  for (auto& b : boxes) {
    b.x = 280.0f * rng.Uniform() - 140.0f;
    b.y = 76.0f * rng.Uniform() - 38.0f;
    b.z = -1.0f + rng.Uniform();
    b.l = 3.5f + 5.0f * rng.Uniform();
    b.w = 1.6f + rng.Uniform();
    b.h = 1.4f + 2.0f * rng.Uniform();
    b.yaw = 12.0f * rng.Uniform() - 6.0f;
    b.score = rng.Uniform();
  }
  return boxes;
}

// A scan-like cloud of n points (x y z each): rings of `per_ring` points 3 m apart from 5 m out,
// smooth in scan order; ground at z = -1.9 except every 7th point, which is up to 0.5 m high.
inline std::vector<float> RingCloud(size_t n, uint64_t seed, size_t per_ring) {
  Lcg rng(seed);
  std::vector<float> xyz(3 * n);
  for (size_t i = 0; i < n; ++i) {
    const double az = 2 * M_PI * static_cast<double>(i % per_ring) / static_cast<double>(per_ring);
    const double r = 5.0 + 3.0 * static_cast<double>(i / per_ring) + 0.02 * rng.Uniform();
    xyz[3 * i] = static_cast<float>(r * std::cos(az));
    xyz[3 * i + 1] = static_cast<float>(r * std::sin(az));
    xyz[3 * i + 2] = (i % 7 == 0) ? 0.5f * rng.Uniform() : -1.9f + 0.02f * rng.Uniform();
  }
  return xyz;
}

// One random edit of a message for the payload mutation loops: flip a bit, overwrite a byte of
// the first `header_bytes`, truncate, or insert a run of equal bytes.
inline void MutateOnce(Lcg& rng, size_t header_bytes, std::vector<uint8_t>* m) {
  const size_t n = m->size();
  switch (rng.Next() % 4) {
    case 0:
      if (n) (*m)[rng.Next() % n] ^= static_cast<uint8_t>(1u << (rng.Next() % 8));
      break;
    case 1:
      if (n) (*m)[rng.Next() % std::min(n, header_bytes)] = rng.Next() & 0xff;
      break;
    case 2:
      m->resize(n ? rng.Next() % n : 0);
      break;
    case 3:
      m->insert(m->begin() + (n ? rng.Next() % (n + 1) : 0), 1 + rng.Next() % 12,
                static_cast<uint8_t>(rng.Next()));
      break;
  }
}

// A zstd frame of n copies of `byte` in RLE blocks of at most 128 KiB, 4 bytes each (one empty
// raw block when n = 0), and a skippable frame (RFC 8878: single segment, 4-byte content size,
// no checksum). The bodies a canonical decoder must refuse are made of these.
inline std::vector<uint8_t> ZstdFrame(uint8_t byte, uint32_t n) {
  std::vector<uint8_t> f = {0x28, 0xb5, 0x2f, 0xfd, 0xa0};
  for (int i = 0; i < 4; ++i) f.push_back(static_cast<uint8_t>(n >> (8 * i)));
  uint32_t left = n;
  do {
    const uint32_t size = std::min<uint32_t>(left, 128 * 1024);
    left -= size;
    // Last-block bit, RLE type (raw when empty), size.
    const uint32_t block = (left == 0 ? 1u : 0u) | (size ? 2u : 0u) | (size << 3);
    for (int i = 0; i < 3; ++i) f.push_back(static_cast<uint8_t>(block >> (8 * i)));
    if (size) f.push_back(byte);
  } while (left > 0);
  return f;
}
inline std::vector<uint8_t> SkippableZstdFrame(const std::vector<uint8_t>& content) {
  const uint32_t n = static_cast<uint32_t>(content.size());
  std::vector<uint8_t> f = {0x50, 0x2a, 0x4d, 0x18};
  for (int i = 0; i < 4; ++i) f.push_back(static_cast<uint8_t>(n >> (8 * i)));
  f.insert(f.end(), content.begin(), content.end());
  return f;
}
inline std::vector<uint8_t> Concat(std::vector<uint8_t> a, const std::vector<uint8_t>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Recomputes a message's checksum over everything before it.
inline void Reseal(std::vector<uint8_t>* m) {
  const size_t n = m->size() - kChecksumSize;
  internal::Put<uint64_t>(m->data() + n, internal::Checksum(m->data(), n));
}
// The header (its body_bytes set to the body's size), the body and a valid checksum.
inline std::vector<uint8_t> Sealed(MessageHeader h, const std::vector<uint8_t>& body) {
  h.body_bytes = static_cast<uint32_t>(body.size());
  std::vector<uint8_t> m(kHeaderSize);
  internal::WriteHeader(h, m.data());
  m = Concat(m, body);
  m.resize(m.size() + kChecksumSize);
  Reseal(&m);
  return m;
}

// A valid message that costs far more to decode than it weighs (issue 19): every cell of an
// h x w grid with c fp32 channels of zeros, in a zstd body of RLE blocks, so about 4 body bytes
// claim 128 KiB of values (h = w = 1000, c = 256: 31 KB claiming 1 GB).
inline std::vector<uint8_t> AmplifiedMessage(int h, int w, int c) {
  MessageHeader hd;
  hd.zstd = true;
  hd.quant = Quant::kFp32;
  hd.policy = Policy::kDense;
  hd.index_coding = IndexCoding::kAll;
  hd.height = h;
  hd.width = w;
  hd.channels = hd.compressed_channels = c;
  hd.k = hd.cells();
  hd.meta = MakeMeta(h, w);
  hd.index_bytes = 0;
  hd.payload_bytes = static_cast<uint32_t>(PayloadBytes(Quant::kFp32, hd.k, c));
  return Sealed(hd, ZstdFrame(0, hd.payload_bytes));
}

}  // namespace fadelink::codec::testing
