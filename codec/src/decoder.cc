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
}  // namespace

struct Decoder::Impl {
  DecoderOptions options;
  std::vector<uint8_t> body;             // zstd output
  std::vector<int32_t> cells;            // dense decode
  std::vector<float> coded;              // [rows, C'], rows = k rounded up to kChunkRows
  std::vector<float> expanded;           // [k, C]
  core::RowMatrixXf chunk;               // fixed-size decompressor output (see encoder.cc)
  core::Tensor coded_map;                // non-pointwise decompressors
  ZSTD_DCtx* zstd = nullptr;

  ~Impl() { ZSTD_freeDCtx(zstd); }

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
  if (raw > options.max_output_bytes)
    return Status(StatusCode::kResourceExhausted,
                  "message body of " + std::to_string(raw) + " bytes exceeds the decoder limit");
  const uint8_t* section = bytes.data() + kHeaderSize;
  if (h.zstd) {
    if (zstd == nullptr) zstd = ZSTD_createDCtx();
    if (zstd == nullptr) return Status(StatusCode::kInternal, "ZSTD_createDCtx failed");
    FADELINK_RETURN_IF_ERROR(CheckOneZstdFrame({section, h.body_bytes}));
    body.resize(raw);
    const size_t n = ZSTD_decompressDCtx(zstd, body.data(), raw, section, h.body_bytes);
    if (ZSTD_isError(n))
      return Status(StatusCode::kCorrupt,
                    std::string("zstd body does not decode: ") + ZSTD_getErrorName(n));
    if (n != raw)
      return Status(StatusCode::kCorrupt, "zstd body decodes to " + std::to_string(n) +
                                              " bytes, the header says " + std::to_string(raw));
    section = body.data();
  }
  FADELINK_RETURN_IF_ERROR(
      internal::ReadIndex(h.index_coding, {section, h.index_bytes}, h.k, h.cells(), cells));
  const int64_t rows = (h.k + kChunkRows - 1) / kChunkRows * kChunkRows;
  coded.resize(static_cast<size_t>(rows) * h.compressed_channels);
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
  expanded.resize(static_cast<size_t>(k) * channels);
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

Status CheckOutput(size_t floats, size_t limit) {
  if (floats > limit / sizeof(float))
    return Status(StatusCode::kResourceExhausted, "decoded output of " + std::to_string(floats) +
                                                      " floats exceeds the decoder limit");
  return OkStatus();
}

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
  FADELINK_RETURN_IF_ERROR(
      CheckOutput(static_cast<size_t>(out_channels) * static_cast<size_t>(h.cells()),
                  s.options.max_output_bytes));
  FADELINK_RETURN_IF_ERROR(s.DecodeCells(bytes, &out->header, &s.cells));
  const int64_t num_cells = h.cells();
  out->mask.Resize({1, h.height, h.width});
  out->mask.SetZero();
  for (int32_t c : s.cells) out->mask.data()[c] = 1.0f;
  out->features.Resize({out_channels, h.height, h.width});
  if (comp != nullptr && !comp->is_pointwise()) {
    // 3x3 decoders need the coded map, zero where nothing was sent, as OpenCOOD feeds them.
    s.coded_map.Resize({h.compressed_channels, h.height, h.width});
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
  FADELINK_RETURN_IF_ERROR(CheckOutput(static_cast<size_t>(out_channels) * static_cast<size_t>(h.k),
                                       s.options.max_output_bytes));
  FADELINK_RETURN_IF_ERROR(s.DecodeCells(bytes, &out->header, &out->cells));
  out->channels = out_channels;
  const size_t n = static_cast<size_t>(h.k) * out_channels;
  out->values.resize(n);
  if (comp == nullptr) {
    std::copy(s.coded.begin(), s.coded.begin() + n, out->values.begin());
  } else if (comp->is_pointwise()) {
    if (h.k > 0) {
      const float* rows = s.ExpandRows(comp, h.k, h.compressed_channels);
      std::copy(rows, rows + n, out->values.begin());
    }
  } else {
    FADELINK_RETURN_IF_ERROR(
        CheckOutput(static_cast<size_t>(h.channels + h.compressed_channels) * h.cells(),
                    s.options.max_output_bytes));
    s.coded_map.Resize({h.compressed_channels, h.height, h.width});
    s.coded_map.SetZero();
    Scatter(s.coded.data(), out->cells, h.compressed_channels, h.cells(), s.coded_map.data());
    comp->DecompressAtCells(s.coded_map, out->cells, out->values.data());
  }
  return OkStatus();
}

}  // namespace fadelink::codec
