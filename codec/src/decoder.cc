#include <zstd.h>

#include <algorithm>
#include <cstring>
#include <string>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/channel_compressor.h"

namespace fadelink::codec {
namespace {
constexpr int64_t kChunkRows = 64;

// Every buffer one decode fills, in bytes, from the header alone: the decoder charges the sum to
// its budget before it allocates anything (DecoderOptions::max_decode_bytes).
struct DecodeCost {
  uint64_t body = 0;       // zstd output: index + payload sections
  uint64_t cells = 0;      // k int32 (dense decode: the decoder's; sparse: the output's)
  uint64_t coded = 0;      // [k rounded up to kChunkRows, C'] floats
  uint64_t expanded = 0;   // pointwise expansion: [k, C] floats
  uint64_t chunk = 0;      // pointwise expansion: [kChunkRows, C] floats
  uint64_t coded_map = 0;  // 3x3 expansion: C' x H x W
  uint64_t output = 0;     // sparse: [k, channels] values; dense: the map and its mask
  uint64_t total() const { return body + cells + coded + expanded + chunk + coded_map + output; }
};

enum class Api : uint8_t { kSparse, kDense };
// How coded channels become output channels: as sent, a pointwise (1x1) or a map (3x3)
// decompressor.
enum class Expansion : uint8_t { kNone, kPointwise, kMap };

Expansion ExpansionOf(const core::ChannelCompressor* comp) {
  if (comp == nullptr) return Expansion::kNone;
  return comp->is_pointwise() ? Expansion::kPointwise : Expansion::kMap;
}

DecodeCost CostOf(const MessageHeader& h, Api api, Expansion e) {
  constexpr uint64_t kFloat = sizeof(float);
  const uint64_t k = static_cast<uint64_t>(h.k), hw = static_cast<uint64_t>(h.cells());
  const uint64_t cp = static_cast<uint64_t>(h.compressed_channels);
  const uint64_t out_channels = e != Expansion::kNone ? static_cast<uint64_t>(h.channels) : cp;
  const uint64_t rows = (k + kChunkRows - 1) / kChunkRows * kChunkRows;
  DecodeCost c;
  if (h.zstd) c.body = uint64_t{h.index_bytes} + h.payload_bytes;
  c.cells = k * sizeof(int32_t);
  c.coded = rows * cp * kFloat;
  if (e == Expansion::kPointwise && k > 0) {
    c.expanded = k * out_channels * kFloat;
    c.chunk = kChunkRows * out_channels * kFloat;
  }
  if (e == Expansion::kMap) {
    c.coded_map = cp * hw * kFloat;  // a sparse decode expands at the cells, into the output
  }
  c.output = api == Api::kSparse ? k * out_channels * kFloat : (out_channels + 1) * hw * kFloat;
  return c;
}

// Resizes v to n elements; when it must grow, the old buffer goes first and the new one is
// exactly n (std::vector's growth could double it), so the decode allocates what it charged.
template <typename V>
void FitVector(V* v, size_t n) {
  if (v->capacity() < n) {
    V().swap(*v);
    v->reserve(n);
  }
  v->resize(n);
}
void FitTensor(core::Tensor* t, core::Shape3 shape) {
  if (t->capacity() < static_cast<size_t>(shape.size())) *t = core::Tensor();
  t->Resize(shape);
}

}  // namespace

size_t DecodeBudget(int height, int width, int channels) {
  // The costliest valid message of this shape: every cell, fp32 in a zstd body, C' = C, expanded
  // or not, whichever decode and expansion costs most.
  MessageHeader h;
  h.zstd = true;
  h.height = std::max(height, 0);
  h.width = std::max(width, 0);
  h.channels = h.compressed_channels = std::max(channels, 0);
  h.k = h.cells();
  h.index_bytes = 0;
  const uint64_t payload = static_cast<uint64_t>(h.k) * h.channels * sizeof(float);
  h.payload_bytes = static_cast<uint32_t>(std::min<uint64_t>(payload, UINT32_MAX));
  uint64_t cost = 0;
  for (Api api : {Api::kSparse, Api::kDense})
    for (Expansion e : {Expansion::kNone, Expansion::kPointwise, Expansion::kMap})
      cost = std::max(cost, CostOf(h, api, e).total());
  return static_cast<size_t>(std::min<uint64_t>(cost, SIZE_MAX));
}

struct Decoder::Impl {
  DecoderOptions options;
  std::vector<uint8_t> body;    // zstd output
  std::vector<int32_t> cells;   // dense decode
  std::vector<float> coded;     // [rows, C'], rows = k rounded up to kChunkRows
  std::vector<float> expanded;  // [k, C]
  core::RowMatrixXf chunk;      // fixed-size decompressor output (see encoder.cc)
  core::Tensor coded_map;       // non-pointwise decompressors
  ZSTD_DCtx* zstd = nullptr;

  ~Impl() { ZSTD_freeDCtx(zstd); }

  // Charges this message's cost to the budget: kResourceExhausted when it is over, before
  // anything is allocated. The decoder's buffers kept from earlier messages count with what they
  // hold beyond this message's need; when that would break the budget they are released first.
  Status Charge(const MessageHeader& h, const DecodeCost& cost);
  // Header, size, checksum, body, index and dequantisation; fills *header, *cells and
  // coded[0 .. k * C').
  Status DecodeCells(std::span<const uint8_t> bytes, MessageHeader* header,
                     std::vector<int32_t>* cells);
  // The decompressor to apply for expansion, or nullptr for identity.
  StatusOr<const core::ChannelCompressor*> Expander(const MessageHeader& h,
                                                    Channels channels) const;
  // Expands coded rows to C channels (pointwise decompressors); returns the [rows, C] block.
  const float* ExpandRows(const core::ChannelCompressor* comp, int64_t k, int compressed_channels);
};

Status Decoder::Impl::Charge(const MessageHeader& h, const DecodeCost& cost) {
  const uint64_t total = cost.total();
  if (total > options.max_decode_bytes)
    return Status(StatusCode::kResourceExhausted,
                  "decoding this message (" + std::to_string(h.k) + " of " +
                      std::to_string(h.height) + " x " + std::to_string(h.width) + " cells, C' " +
                      std::to_string(h.compressed_channels) + " of C " +
                      std::to_string(h.channels) + ") needs " + std::to_string(total) +
                      " bytes; the decoder's budget is " +
                      std::to_string(options.max_decode_bytes));
  auto surplus = [](uint64_t held, uint64_t need) { return held > need ? held - need : 0; };
  const uint64_t kept = surplus(body.capacity(), cost.body) +
                        surplus(cells.capacity() * sizeof(int32_t), cost.cells) +
                        surplus(coded.capacity() * sizeof(float), cost.coded) +
                        surplus(expanded.capacity() * sizeof(float), cost.expanded) +
                        surplus(chunk.size() * sizeof(float), cost.chunk) +
                        surplus(coded_map.capacity() * sizeof(float), cost.coded_map);
  if (total + kept > options.max_decode_bytes) {
    std::vector<uint8_t>().swap(body);
    std::vector<int32_t>().swap(cells);
    std::vector<float>().swap(coded);
    std::vector<float>().swap(expanded);
    chunk = core::RowMatrixXf();
    coded_map = core::Tensor();
  }
  return OkStatus();
}

Decoder::Decoder(const DecoderOptions& options) : impl_(std::make_unique<Impl>()) {
  impl_->options = options;
}
Decoder::~Decoder() = default;

StatusOr<MessageHeader> Decoder::PeekHeader(std::span<const uint8_t> bytes) {
  return internal::ParseHeader(bytes);
}

namespace {

// The wire format's body is exactly one zstd frame: ZSTD_decompressDCtx alone would also accept
// concatenated frames and skippable frames, so two encodings of one message would both verify.
// kUnsupported, a code no other decode failure uses, so a receiver can tell it apart.
Status CheckOneZstdFrame(std::span<const uint8_t> body) {
  if (body.size() >= 4 && (internal::Get<uint32_t>(body.data()) & ZSTD_MAGIC_SKIPPABLE_MASK) ==
                              ZSTD_MAGIC_SKIPPABLE_START)
    return Status(StatusCode::kUnsupported,
                  "zstd body starts with a skippable frame; the format is one zstd frame");
  const size_t first = ZSTD_findFrameCompressedSize(body.data(), body.size());
  if (ZSTD_isError(first))
    return Status(StatusCode::kCorrupt,
                  std::string("zstd body does not decode: ") + ZSTD_getErrorName(first));
  if (first != body.size())
    return Status(StatusCode::kUnsupported,
                  "zstd body has " + std::to_string(body.size() - first) +
                      " bytes after its first frame; the format is one frame");
  return OkStatus();
}

}  // namespace

Status Decoder::Impl::DecodeCells(std::span<const uint8_t> bytes, MessageHeader* header,
                                  std::vector<int32_t>* cells) {
  FADELINK_ASSIGN_OR_RETURN(*header, internal::ParseHeader(bytes));
  const MessageHeader& h = *header;
  const size_t total = h.total_bytes();
  if (bytes.size() < total)
    return Status(StatusCode::kTruncated, "message has " + std::to_string(bytes.size()) +
                                              " bytes, its header says " + std::to_string(total));
  if (bytes.size() > total)
    return Status(StatusCode::kCorrupt, "message has " + std::to_string(bytes.size() - total) +
                                            " bytes after its checksum");
  const size_t signed_bytes = kHeaderSize + h.body_bytes;
  const uint64_t expected = internal::Get<uint64_t>(bytes.data() + signed_bytes);
  if (internal::Checksum(bytes.data(), signed_bytes) != expected)
    return Status(StatusCode::kChecksumMismatch, "XXH3-64 of the message does not match");
  const size_t raw = size_t{h.index_bytes} + h.payload_bytes;
  const uint8_t* section = bytes.data() + kHeaderSize;
  if (h.zstd) {
    if (zstd == nullptr) zstd = ZSTD_createDCtx();
    if (zstd == nullptr) return Status(StatusCode::kInternal, "ZSTD_createDCtx failed");
    FADELINK_RETURN_IF_ERROR(CheckOneZstdFrame({section, h.body_bytes}));
    FitVector(&body, raw);
    const size_t n = ZSTD_decompressDCtx(zstd, body.data(), raw, section, h.body_bytes);
    if (ZSTD_isError(n))
      return Status(StatusCode::kCorrupt,
                    std::string("zstd body does not decode: ") + ZSTD_getErrorName(n));
    if (n != raw)
      return Status(StatusCode::kCorrupt, "zstd body decodes to " + std::to_string(n) +
                                              " bytes, the header says " + std::to_string(raw));
    section = body.data();
  }
  FitVector(cells, static_cast<size_t>(h.k));
  FADELINK_RETURN_IF_ERROR(
      internal::ReadIndex(h.index_coding, {section, h.index_bytes}, h.k, h.cells(), cells));
  const int64_t rows = (h.k + kChunkRows - 1) / kChunkRows * kChunkRows;
  FitVector(&coded, static_cast<size_t>(rows) * h.compressed_channels);
  FADELINK_RETURN_IF_ERROR(internal::Dequantize(h.quant, {section + h.index_bytes, h.payload_bytes},
                                                h.k, h.compressed_channels, coded.data()));
  std::fill(coded.begin() + h.k * h.compressed_channels, coded.end(), 0.0f);
  return OkStatus();
}

StatusOr<const core::ChannelCompressor*> Decoder::Impl::Expander(const MessageHeader& h,
                                                                 Channels channels) const {
  if (channels == Channels::kCoded || h.compressed_channels == h.channels) return nullptr;
  const core::ChannelCompressor* comp = options.compressor;
  if (comp == nullptr)
    return Status(StatusCode::kFailedPrecondition,
                  "message carries C' = " + std::to_string(h.compressed_channels) + " of C = " +
                      std::to_string(h.channels) + " channels and the decoder has no decompressor");
  if (comp->in_channels() != h.channels || comp->out_channels() != h.compressed_channels)
    return Status(StatusCode::kShapeMismatch,
                  "decompressor maps " + std::to_string(comp->out_channels()) + " -> " +
                      std::to_string(comp->in_channels()) + " channels, message needs " +
                      std::to_string(h.compressed_channels) + " -> " + std::to_string(h.channels));
  return comp;
}

const float* Decoder::Impl::ExpandRows(const core::ChannelCompressor* comp, int64_t k,
                                       int compressed_channels) {
  const int channels = comp->in_channels();
  FitVector(&expanded, static_cast<size_t>(k) * channels);
  for (int64_t r = 0; r < k; r += kChunkRows) {
    comp->DecompressCells(core::ConstMatrixMap(coded.data() + r * compressed_channels, kChunkRows,
                                               compressed_channels),
                          &chunk);
    const int64_t m = std::min(kChunkRows, k - r);
    std::copy(chunk.data(), chunk.data() + m * channels, expanded.data() + r * channels);
  }
  return expanded.data();
}

namespace {

// [k, channels] rows into a channels x H x W map (cells outer in blocks keeps both sides cached).
void Scatter(const float* rows, const std::vector<int32_t>& cells, int channels, int64_t num_cells,
             float* map) {
  const int64_t k = static_cast<int64_t>(cells.size());
  constexpr int64_t kBlock = 64;
  for (int64_t b = 0; b < k; b += kBlock) {
    const int64_t e = std::min(k, b + kBlock);
    for (int c = 0; c < channels; ++c) {
      float* plane = map + c * num_cells;
      for (int64_t i = b; i < e; ++i) plane[cells[i]] = rows[i * channels + c];
    }
  }
}

// Zero-fills a channels x H x W map and scatters [k, channels] rows into it, 16 planes at a
// time: the group's planes are written while they are still in cache and each row's 16 values
// are one cache line, so both sides are streamed once.
void ZeroAndScatter(const float* rows, const std::vector<int32_t>& cells, int channels,
                    int64_t num_cells, float* map) {
  const int64_t k = static_cast<int64_t>(cells.size());
  constexpr int kGroup = 16;
  for (int c0 = 0; c0 < channels; c0 += kGroup) {
    const int g = std::min(kGroup, channels - c0);
    float* base = map + c0 * num_cells;
    if (k < num_cells) std::memset(base, 0, static_cast<size_t>(g * num_cells) * sizeof(float));
    for (int64_t i = 0; i < k; ++i) {
      const float* row = rows + i * channels + c0;
      float* cell = base + cells[i];
      for (int j = 0; j < g; ++j) cell[j * num_cells] = row[j];
    }
  }
}

}  // namespace

Status Decoder::DecodeDense(std::span<const uint8_t> bytes, DenseMessage* out, Channels channels) {
  Impl& s = *impl_;
  FADELINK_ASSIGN_OR_RETURN(MessageHeader h, internal::ParseHeader(bytes));
  FADELINK_ASSIGN_OR_RETURN(const core::ChannelCompressor* comp, s.Expander(h, channels));
  const int out_channels = comp != nullptr ? h.channels : h.compressed_channels;
  FADELINK_RETURN_IF_ERROR(s.Charge(h, CostOf(h, Api::kDense, ExpansionOf(comp))));
  FADELINK_RETURN_IF_ERROR(s.DecodeCells(bytes, &out->header, &s.cells));
  const int64_t num_cells = h.cells();
  FitTensor(&out->mask, {1, h.height, h.width});
  out->mask.SetZero();
  for (int32_t c : s.cells) out->mask.data()[c] = 1.0f;
  FitTensor(&out->features, {out_channels, h.height, h.width});
  if (comp != nullptr && !comp->is_pointwise()) {
    // 3x3 decoders need the coded map, zero where nothing was sent, as OpenCOOD feeds them.
    FitTensor(&s.coded_map, {h.compressed_channels, h.height, h.width});
    s.coded_map.SetZero();
    Scatter(s.coded.data(), s.cells, h.compressed_channels, num_cells, s.coded_map.data());
    comp->DecompressSparseMap(s.coded_map, s.cells, &out->features);
    return OkStatus();
  }
  const float* rows = s.coded.data();
  if (comp != nullptr && h.k > 0) rows = s.ExpandRows(comp, h.k, h.compressed_channels);
  ZeroAndScatter(rows, s.cells, out_channels, num_cells, out->features.data());
  return OkStatus();
}

Status Decoder::DecodeSparse(std::span<const uint8_t> bytes, SparseMessage* out,
                             Channels channels) {
  Impl& s = *impl_;
  FADELINK_ASSIGN_OR_RETURN(MessageHeader h, internal::ParseHeader(bytes));
  FADELINK_ASSIGN_OR_RETURN(const core::ChannelCompressor* comp, s.Expander(h, channels));
  const int out_channels = comp != nullptr ? h.channels : h.compressed_channels;
  FADELINK_RETURN_IF_ERROR(s.Charge(h, CostOf(h, Api::kSparse, ExpansionOf(comp))));
  FADELINK_RETURN_IF_ERROR(s.DecodeCells(bytes, &out->header, &out->cells));
  out->channels = out_channels;
  const size_t n = static_cast<size_t>(h.k) * out_channels;
  FitVector(&out->values, n);
  if (comp == nullptr) {
    std::copy(s.coded.begin(), s.coded.begin() + n, out->values.begin());
  } else if (comp->is_pointwise()) {
    if (h.k > 0) {
      const float* rows = s.ExpandRows(comp, h.k, h.compressed_channels);
      std::copy(rows, rows + n, out->values.begin());
    }
  } else {
    FitTensor(&s.coded_map, {h.compressed_channels, h.height, h.width});
    s.coded_map.SetZero();
    Scatter(s.coded.data(), out->cells, h.compressed_channels, h.cells(), s.coded_map.data());
    comp->DecompressAtCells(s.coded_map, out->cells, out->values.data());
  }
  return OkStatus();
}

}  // namespace fadelink::codec
