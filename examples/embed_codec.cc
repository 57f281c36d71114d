// Embeds fadelink::codec in a stack of its own: encodes a synthetic 64 x 48 x 176 map with the
// FadeLead policy at 5 % straight into a buffer the caller owns (standing in for a DDS loan or a
// ring-buffer slot, sized by MaxEncodedSize), decodes it dense and sparse, prints the sizes and
// the error, and exits non-zero if the round trip is not within fp16's bound.
#include <cmath>
#include <cstdio>
#include <span>
#include <string>
#include <vector>

#include "fadelink/codec/codec.h"
#include "fadelink/core/bev_grid.h"

int main() {
  namespace codec = fadelink::codec;
  using fadelink::core::Tensor;
  const fadelink::core::BevGrid grid = fadelink::core::BevGrid::Opv2v();  // 176 x 48 cells
  const int c = 64, h = grid.height(), w = grid.width();
  Tensor features(c, h, w), confidence(1, h, w), density(1, h, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      confidence.at(0, y, x) = 0.5f + 0.5f * std::sin(0.3f * x) * std::cos(0.2f * y);
      density.at(0, y, x) = static_cast<float>((x * 7 + y * 3) % 20);
      for (int ch = 0; ch < c; ++ch)
        features.at(ch, y, x) = std::sin(0.01f * (ch + 1) * (x + 2 * y));
    }

  codec::EncoderOptions options;
  options.policy = codec::Policy::kFadeLead;
  options.ratio = 0.05f;
  options.quant = codec::Quant::kFp16;
  auto encoder = codec::Encoder::Create(options);
  if (!encoder.ok()) {
    std::fprintf(stderr, "%s\n", encoder.status().ToString().c_str());
    return 1;
  }
  codec::MessageMeta meta;
  meta.sender = 1;
  meta.grid = grid;
  std::vector<uint8_t> slot(codec::MaxEncodedSize(h, w, c, options.quant));
  size_t written = 0;
  codec::EncodeStats stats;
  if (auto s = (*encoder)->Encode({features, confidence, density, {}, {}}, meta,
                                  std::span<uint8_t>(slot), &written, &stats);
      !s.ok()) {
    std::fprintf(stderr, "encode: %s\n", s.ToString().c_str());
    return 1;
  }
  const std::span<const uint8_t> bytes(slot.data(), written);

  codec::Decoder decoder;
  codec::DenseMessage dense;
  codec::SparseMessage sparse;
  if (auto s = decoder.DecodeDense(bytes, &dense, codec::Channels::kExpanded); !s.ok()) {
    std::fprintf(stderr, "decode dense: %s\n", s.ToString().c_str());
    return 1;
  }
  if (auto s = decoder.DecodeSparse(bytes, &sparse, codec::Channels::kCoded); !s.ok()) {
    std::fprintf(stderr, "decode sparse: %s\n", s.ToString().c_str());
    return 1;
  }
  double max_err = 0;
  bool ok = sparse.cells.size() == static_cast<size_t>(stats.k) && stats.k == (h * w) / 20;
  const int64_t n = int64_t{h} * w;
  for (size_t i = 0; i < sparse.cells.size(); ++i)
    for (int ch = 0; ch < c; ++ch) {
      const float x = features.data()[ch * n + sparse.cells[i]];
      const float y = sparse.values[i * c + ch];
      max_err = std::max(max_err, double(std::fabs(x - y)));
      ok = ok && std::fabs(x - y) <= std::fabs(x) * 0x1p-11f + 0x1p-24f &&
           dense.features.data()[ch * n + sparse.cells[i]] == y &&
           dense.mask.data()[sparse.cells[i]] == 1.0f;
    }
  std::printf(
      "embed_codec: %lld of %lld cells, %zu bytes (dense fp32 %lld), index %s, max abs error %.3g: "
      "%s\n",
      static_cast<long long>(stats.k), static_cast<long long>(n), bytes.size(),
      static_cast<long long>(features.size() * 4),
      std::string(codec::IndexCodingName(stats.index_coding)).c_str(), max_err,
      ok ? "round trip OK" : "ROUND TRIP WRONG");
  return ok ? 0 : 1;
}
