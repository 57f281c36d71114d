#include <zstd.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "codec_internal.h"
#include "fadelink/codec/codec.h"
#include "fadelink/core/channel_compressor.h"
#include "selection.h"

namespace fadelink::codec {
namespace {

constexpr int64_t kChunkRows = 64;

Status ValidateOptions(const EncoderOptions& o) {
  auto invalid = [](std::string m) { return Status(StatusCode::kInvalidArgument, std::move(m)); };
  if (!(o.ratio >= 0.0f && o.ratio <= 1.0f))
    return invalid("ratio " + std::to_string(o.ratio) + " outside [0, 1]");
  if (o.threshold && !std::isfinite(*o.threshold)) return invalid("threshold is not finite");
  if (static_cast<uint8_t>(o.quant) > static_cast<uint8_t>(Quant::kInt8))
    return invalid("unknown quantisation");
  if (static_cast<uint8_t>(o.policy) > static_cast<uint8_t>(Policy::kCbp))
    return invalid("unknown policy");
  if (o.zstd_level < 0 || o.zstd_level > ZSTD_maxCLevel())
    return invalid("zstd level " + std::to_string(o.zstd_level) + " outside 0.." +
                   std::to_string(ZSTD_maxCLevel()));
  if (o.smooth_kernel < 1 || o.smooth_kernel % 2 == 0)
    return invalid("smoothing kernel must be odd and positive");
  if (!(o.smooth_sigma > 0.0f) || !std::isfinite(o.smooth_sigma))
    return invalid("smoothing sigma must be positive and finite");
  if (!std::isfinite(o.cosdh_demand_points)) return invalid("cosdh demand points not finite");
  if (!(o.cbp.r >= 0.0f && o.cbp.r <= 1.0f) || !(o.cbp.tau >= 0.0f && o.cbp.tau <= 1.0f))
    return invalid("cbp r and tau must lie in [0, 1]");
  if (o.compressor != nullptr && (o.compressor->out_channels() < 1 ||
                                  o.compressor->out_channels() > o.compressor->in_channels() ||
                                  o.compressor->in_channels() > 65535))
    return invalid("compressor must map C to 1 <= C' <= C <= 65535 channels");
  return OkStatus();
}

Status ValidateMeta(const MessageMeta& meta, int height, int width) {
  if (meta.pose[12] != 0.0f || meta.pose[13] != 0.0f || meta.pose[14] != 0.0f ||
      meta.pose[15] != 1.0f)
    return Status(StatusCode::kInvalidArgument, "pose last row must be 0 0 0 1");
  for (float v : meta.pose)
    if (!std::isfinite(v)) return Status(StatusCode::kInvalidArgument, "pose is not finite");
  FADELINK_RETURN_IF_ERROR(meta.grid.Validate());
  if (meta.grid.width() != width || meta.grid.height() != height)
    return Status(StatusCode::kShapeMismatch,
                  "grid is " + std::to_string(meta.grid.width()) + " x " +
                      std::to_string(meta.grid.height()) + " cells, features are W x H = " +
                      std::to_string(width) + " x " + std::to_string(height));
  if (meta.grid.downsample > 65535)
    return Status(StatusCode::kOutOfRange, "grid downsample exceeds 65535");
  return OkStatus();
}

}  // namespace

CurriculumSchedule::CurriculumSchedule(float r0, float gamma, int period_epochs, float floor)
    : r0_(r0), gamma_(gamma), period_(std::max(period_epochs, 1)), floor_(floor) {}

float CurriculumSchedule::RatioAt(int epoch) const {
  const int stage = std::max(epoch, 0) / period_;
  const float r = r0_ * std::pow(gamma_, static_cast<float>(stage));
  return r < floor_ ? 0.0f : r;
}

struct Encoder::Impl {
  EncoderOptions options;
  internal::Selector selector;
  Selection selection;
  std::vector<int32_t> cells;         // sent cells, increasing
  std::vector<int32_t> plan_scratch;  // rate control
  std::vector<float> gathered;        // [rows, C], rows = k rounded up to kChunkRows
  // The compressor runs on fixed kChunkRows-row blocks: Eigen matrices reallocate on every size
  // change, and small blocks keep Eigen's GEMM workspace on the stack.
  core::RowMatrixXf chunk;
  core::Tensor compressed_map;  // non-pointwise compressors
  std::vector<float> coded;     // [k, C'] after compression
  std::vector<uint8_t> zstd_out;
  ZSTD_CCtx* zstd = nullptr;
  // The message being encoded, between Prepare and Write.
  MessageHeader header;
  const float* coded_values = nullptr;  // [k, C'] to quantise
  bool budget_limited = false;

  ~Impl() { ZSTD_freeCCtx(zstd); }

  // Selection, rate control, gathering and channel compression: fills header (all but the
  // zstd flag and body size), cells and coded_values.
  Status Prepare(const EncodeInput& input, const MessageMeta& meta);
  // The cells that go out: the policy's selection cut by the byte budget, sorted.
  Status PlanCells(int h, int w, int compressed_channels);
  // [k, C'] values of the cells for a pointwise compressor (or none), or after compressing the
  // whole map.
  Status GatherPointwise(const core::ConstTensorView& f, int compressed_channels);
  Status GatherCompressedMap(const core::ConstTensorView& f, int compressed_channels);
  // Writes the prepared message into out (at least RawSize() bytes); the message's size.
  StatusOr<size_t> Write(std::span<uint8_t> out);
  size_t RawSize() const {
    return kHeaderSize + header.index_bytes + header.payload_bytes + kChecksumSize;
  }
  void FillStats(size_t total_bytes, EncodeStats* stats) const;
};

Status Encoder::Impl::PlanCells(int h, int w, int compressed_channels) {
  int64_t k = selection.selected;
  budget_limited = false;
  if (options.byte_budget > 0) {
    FADELINK_ASSIGN_OR_RETURN(
        RatePlan plan, PlanRate(selection.ranking, k, h, w, compressed_channels, options.quant,
                                options.byte_budget, &plan_scratch));
    budget_limited = plan.k < k;
    k = plan.k;
  }
  cells.assign(selection.ranking.begin(), selection.ranking.begin() + k);
  std::sort(cells.begin(), cells.end());
  return OkStatus();
}

Status Encoder::Impl::GatherPointwise(const core::ConstTensorView& f, int compressed_channels) {
  const core::ChannelCompressor* comp = options.compressor;
  const int channels = f.channels();
  const int64_t num_cells = int64_t{f.height()} * f.width();
  const int64_t k = static_cast<int64_t>(cells.size());
  // Gather [k, C] (rows padded to whole chunks for the compressor), channel-outer so each
  // plane is read in increasing address order.
  const int64_t rows = (k + kChunkRows - 1) / kChunkRows * kChunkRows;
  gathered.resize(static_cast<size_t>(rows) * channels);
  // 16 planes at a time: each row's 16 values are one cache line and the 16 planes are read
  // as streams (a plain channel-outer loop misses the cache on every write for large k).
  constexpr int kGroup = 16;
  for (int c0 = 0; c0 < channels; c0 += kGroup) {
    const int g = std::min(kGroup, channels - c0);
    const float* base = f.data() + c0 * num_cells;
    for (int64_t i = 0; i < k; ++i) {
      const float* cell = base + cells[i];
      float* row = gathered.data() + i * channels + c0;
      for (int j = 0; j < g; ++j) row[j] = cell[j * num_cells];
    }
  }
  std::fill(gathered.begin() + k * channels, gathered.begin() + rows * channels, 0.0f);
  // NaN / Inf: only the cells that go out are read; a non-finite one is refused.
  for (int64_t i = 0; i < k * channels; ++i)
    if (!std::isfinite(gathered[i]))
      return Status(StatusCode::kInvalidArgument, "non-finite feature at cell " +
                                                      std::to_string(cells[i / channels]) +
                                                      ", channel " + std::to_string(i % channels));
  coded_values = gathered.data();
  if (comp != nullptr && k > 0) {
    coded.resize(static_cast<size_t>(k) * compressed_channels);
    for (int64_t r = 0; r < k; r += kChunkRows) {
      comp->CompressCells(
          core::ConstMatrixMap(gathered.data() + r * channels, kChunkRows, channels), &chunk);
      const int64_t m = std::min(kChunkRows, k - r);
      std::copy(chunk.data(), chunk.data() + m * compressed_channels,
                coded.data() + r * compressed_channels);
    }
    coded_values = coded.data();
  }
  return OkStatus();
}

Status Encoder::Impl::GatherCompressedMap(const core::ConstTensorView& f, int compressed_channels) {
  const int64_t k = static_cast<int64_t>(cells.size());
  options.compressor->CompressMap(f, &compressed_map);
  coded.resize(static_cast<size_t>(k) * compressed_channels);
  for (int c = 0; c < compressed_channels; ++c) {
    const float* plane = compressed_map.channel_data(c);
    for (int64_t i = 0; i < k; ++i) coded[i * compressed_channels + c] = plane[cells[i]];
  }
  for (int64_t i = 0; i < k * compressed_channels; ++i)
    if (!std::isfinite(coded[i]))
      return Status(StatusCode::kInvalidArgument,
                    "non-finite compressed feature at cell " +
                        std::to_string(cells[i / compressed_channels]));
  coded_values = coded.data();
  return OkStatus();
}

Status Encoder::Impl::Prepare(const EncodeInput& input, const MessageMeta& meta) {
  const EncoderOptions& o = options;
  FADELINK_RETURN_IF_ERROR(selector.Run(o, input, &selection));
  const core::ConstTensorView& f = input.features;
  const int channels = f.channels(), h = f.height(), w = f.width();
  FADELINK_RETURN_IF_ERROR(ValidateMeta(meta, h, w));
  const core::ChannelCompressor* comp = o.compressor;
  if (comp != nullptr && comp->in_channels() != channels)
    return Status(StatusCode::kShapeMismatch,
                  "compressor takes " + std::to_string(comp->in_channels()) +
                      " channels, features have " + std::to_string(channels));
  const int compressed_channels = comp != nullptr ? comp->out_channels() : channels;
  FADELINK_RETURN_IF_ERROR(PlanCells(h, w, compressed_channels));
  if (comp == nullptr || comp->is_pointwise()) {
    FADELINK_RETURN_IF_ERROR(GatherPointwise(f, compressed_channels));
  } else {
    FADELINK_RETURN_IF_ERROR(GatherCompressedMap(f, compressed_channels));
  }

  const int64_t k = static_cast<int64_t>(cells.size());
  header = MessageHeader{};
  header.quant = o.quant;
  header.policy = o.policy;
  header.height = h;
  header.width = w;
  header.channels = channels;
  header.compressed_channels = compressed_channels;
  header.k = k;
  header.meta = meta;
  size_t index_bytes = 0;
  header.index_coding = internal::ChooseIndexCoding(cells, int64_t{h} * w, &index_bytes);
  const size_t payload_bytes = PayloadBytes(o.quant, k, compressed_channels);
  if (index_bytes + payload_bytes > 0xffffffffu)
    return Status(StatusCode::kOutOfRange, "message body exceeds 4 GiB");
  header.index_bytes = static_cast<uint32_t>(index_bytes);
  header.payload_bytes = static_cast<uint32_t>(payload_bytes);
  return OkStatus();
}

StatusOr<size_t> Encoder::Impl::Write(std::span<uint8_t> out) {
  const size_t raw = size_t{header.index_bytes} + header.payload_bytes;
  if (out.size() < kHeaderSize + raw + kChecksumSize)
    return Status(StatusCode::kResourceExhausted,
                  "output buffer holds " + std::to_string(out.size()) +
                      " bytes, the message needs " +
                      std::to_string(kHeaderSize + raw + kChecksumSize) +
                      " (MaxEncodedSize bounds every message)");
  uint8_t* body = out.data() + kHeaderSize;
  internal::WriteIndex(header.index_coding, cells, header.cells(), body);
  FADELINK_RETURN_IF_ERROR(internal::Quantize(options.quant, coded_values, header.k,
                                              header.compressed_channels,
                                              body + header.index_bytes));
  size_t body_bytes = raw;
  header.zstd = false;
  if (options.zstd_level > 0 && raw > 0) {
    if (zstd == nullptr) zstd = ZSTD_createCCtx();
    if (zstd == nullptr) return Status(StatusCode::kInternal, "ZSTD_createCCtx failed");
    zstd_out.resize(ZSTD_compressBound(raw));
    const size_t n =
        ZSTD_compressCCtx(zstd, zstd_out.data(), zstd_out.size(), body, raw, options.zstd_level);
    if (!ZSTD_isError(n) && n < raw) {  // kept only when it shrinks
      std::memcpy(body, zstd_out.data(), n);
      body_bytes = n;
      header.zstd = true;
    }
  }
  header.body_bytes = static_cast<uint32_t>(body_bytes);
  internal::WriteHeader(header, out.data());
  const size_t signed_bytes = kHeaderSize + body_bytes;
  internal::Put<uint64_t>(out.data() + signed_bytes, internal::Checksum(out.data(), signed_bytes));
  return signed_bytes + kChecksumSize;
}

void Encoder::Impl::FillStats(size_t total_bytes, EncodeStats* stats) const {
  if (stats == nullptr) return;
  stats->k = header.k;
  stats->candidates = selection.selected;
  stats->ratio = static_cast<double>(header.k) / static_cast<double>(header.cells());
  stats->index_coding = header.index_coding;
  stats->index_bytes = header.index_bytes;
  stats->payload_bytes = header.payload_bytes;
  stats->body_bytes = header.body_bytes;
  stats->total_bytes = total_bytes;
  stats->zstd = header.zstd;
  stats->budget_limited = budget_limited;
}

Encoder::Encoder(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Encoder::~Encoder() = default;

StatusOr<std::unique_ptr<Encoder>> Encoder::Create(const EncoderOptions& options) {
  FADELINK_RETURN_IF_ERROR(ValidateOptions(options));
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  return std::unique_ptr<Encoder>(new Encoder(std::move(impl)));
}

const EncoderOptions& Encoder::options() const { return impl_->options; }

Status Encoder::SetOptions(const EncoderOptions& options) {
  FADELINK_RETURN_IF_ERROR(ValidateOptions(options));
  impl_->options = options;
  return OkStatus();
}

Status Encoder::Select(const EncodeInput& input, Selection* out) {
  return impl_->selector.Run(impl_->options, input, out);
}

size_t Encoder::EncodedSize(std::span<const int32_t> cells, int height, int width,
                            int compressed_channels) const {
  std::vector<int32_t> sorted(cells.begin(), cells.end());
  std::sort(sorted.begin(), sorted.end());
  size_t index_bytes = 0;
  internal::ChooseIndexCoding(sorted, int64_t{height} * width, &index_bytes);
  return kHeaderSize + index_bytes +
         PayloadBytes(impl_->options.quant, static_cast<int64_t>(cells.size()),
                      compressed_channels) +
         kChecksumSize;
}

Status Encoder::Encode(const EncodeInput& input, const MessageMeta& meta, std::span<uint8_t> out,
                       size_t* written, EncodeStats* stats) {
  FADELINK_RETURN_IF_ERROR(impl_->Prepare(input, meta));
  FADELINK_ASSIGN_OR_RETURN(const size_t n, impl_->Write(out));
  if (written != nullptr) *written = n;
  impl_->FillStats(n, stats);
  return OkStatus();
}

Status Encoder::Encode(const EncodeInput& input, const MessageMeta& meta, std::vector<uint8_t>* out,
                       EncodeStats* stats) {
  FADELINK_RETURN_IF_ERROR(impl_->Prepare(input, meta));
  out->resize(impl_->RawSize());
  FADELINK_ASSIGN_OR_RETURN(const size_t n, impl_->Write(*out));
  out->resize(n);
  impl_->FillStats(n, stats);
  return OkStatus();
}

}  // namespace fadelink::codec
