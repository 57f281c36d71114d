// fadelink::codec: turns a BEV feature map into one self-contained message (wire_format.h) and
// back. Selection policy -> optional channel compression C -> C' -> quantisation -> index coding
// -> optional zstd -> checksum. No middleware dependency: bytes in, bytes out.
//
// Thread safety: an Encoder or Decoder is a reusable context for one thread at a time; distinct
// objects are independent. After the first few messages of a given shape, Encode / Decode*
// allocate nothing (the output buffers keep their capacity; tests/codec/alloc_test.cc proves it).
// Exception: cbp (a training-time policy) lets Eigen allocate its GEMM workspace.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "fadelink/codec/wire_format.h"
#include "fadelink/core/sparse_map.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::core {
class ChannelCompressor;
}

namespace fadelink::codec {

// Borrowed inputs of one encode; the views must stay valid for the call only.
struct EncodeInput {
  core::ConstTensorView features;    // C x H x W
  core::ConstTensorView confidence;  // 1 x H x W in [0, 1]; empty -> EncoderOptions::confidence_fn
  core::ConstTensorView density;     // 1 x H x W points per cell; needed by fadelead and cbp
  // The receiver's own maps, already warped into the sender's frame (request-aware policies).
  core::ConstTensorView receiver_confidence;  // where2comm: score = (1 - this) * smoothed conf
  core::ConstTensorView receiver_density;     // cosdh: demand = this < cosdh_demand_points
};

// CBP (the paper's Algorithm 1). r sets the anchor count k_a = floor(r * H * W) (the top
// background cells by (1 - C) * D); tau the mined count k_tau = floor(tau * H * W). A pool cell's
// similarity is its maximum cosine similarity (over all C feature channels) to any anchor.
// With no anchors (r * H * W < 1) nothing is mined, which is how the curriculum ends.
struct CbpOptions {
  float r = 0.1f;
  float tau = 0.01f;
  // Beyond the paper: with a byte budget, spend whatever the foreground leaves on mined
  // background (best similarity first) instead of stopping at k_tau.
  bool budget_mode = false;
};

// The cell count of a ratio: floor(d * cells) in exact integer arithmetic, where d is the
// shortest decimal that reads back as `ratio` (std::to_chars), i.e. the decimal the user typed
// when it has at most 7 significant digits: 0.2558f gives floor(0.2558 * 8448) = 2160 although
// the float is 0.25580000877; 0.01f (0.0099999998) gives 63 of 6300. Clamped to [0, cells]; NaN
// gives 0. Selection, CBP and every tool that turns a ratio into k use this one function.
int64_t CellsForRatio(float ratio, int64_t cells);

struct EncoderOptions {
  Policy policy = Policy::kFadeLead;
  // Cap on the cells sent: k <= floor(ratio * H * W). Top-k policies send exactly that many.
  float ratio = 0.01f;
  // When set, score > threshold selects (still capped by ratio). kThreshold without a value uses
  // 0.5; where2comm's public code uses 0.01.
  std::optional<float> threshold;
  Quant quant = Quant::kFp16;
  int zstd_level = 0;  // 0: off; 1..22: try zstd, keep it only when the body shrinks
  // > 0: rate control. k becomes the largest prefix of the policy's selection (never more than
  // the ratio / threshold allow; set ratio = 1 for a budget-only cap) whose whole message
  // (header, index section, payload, checksum) is <= byte_budget bytes. Planned without zstd,
  // which can only make the message smaller.
  size_t byte_budget = 0;
  // C -> C' on the sender; nullptr = identity (C' = C). Not owned; must outlive the encoder.
  const core::ChannelCompressor* compressor = nullptr;
  // Where2comm / CoSDH smoothing (core::GaussianSmooth).
  int smooth_kernel = 5;
  float smooth_sigma = 1.0f;
  float cosdh_demand_points = 4.0f;
  CbpOptions cbp;
  // Computes the 1 x H x W confidence from the features when EncodeInput::confidence is empty
  // (e.g. wrapping core's confidence head). Unset and no confidence -> kInvalidArgument.
  std::function<Status(core::ConstTensorView features, core::Tensor* confidence)> confidence_fn;
};

struct EncodeStats {
  int64_t k = 0;           // cells sent
  int64_t candidates = 0;  // cells the policy selected before the byte budget
  double ratio = 0.0;      // k / (H * W), the achieved ratio
  IndexCoding index_coding = IndexCoding::kAll;
  size_t index_bytes = 0, payload_bytes = 0, body_bytes = 0, total_bytes = 0;
  bool zstd = false;            // the body went out zstd-compressed
  bool budget_limited = false;  // the byte budget cut the selection
};

struct Selection;  // fadelink/codec/advanced.h

class Encoder {
 public:
  // kInvalidArgument when an option is out of its domain (ratio outside [0, 1], threshold or
  // sigma not finite, zstd level > 22, compressor with C' < 1).
  static StatusOr<std::unique_ptr<Encoder>> Create(const EncoderOptions& options);
  ~Encoder();
  Encoder(const Encoder&) = delete;
  Encoder& operator=(const Encoder&) = delete;

  const EncoderOptions& options() const;
  // Same checks as Create; takes effect for the next message.
  Status SetOptions(const EncoderOptions& options);

  // Encodes one message into the caller's buffer `out` (e.g. a DDS loan or a ring-buffer slot)
  // and sets *written to its size. out.size() >= MaxEncodedSize(H, W, C', quant) always suffices
  // (wire_format.h); a smaller buffer is refused with kResourceExhausted when the message does
  // not fit, and its contents are then unspecified. Errors:
  // kInvalidArgument (empty grid, confidence/density missing for the policy, non-finite
  // confidence/density, a non-finite feature in a selected cell, pose last row not 0 0 0 1),
  // kShapeMismatch (maps disagree on H x W, grid != W x H, compressor input != C),
  // kOutOfRange (dimension > 65535), kResourceExhausted (byte_budget below the empty message).
  // Encoding the same input twice gives identical bytes.
  Status Encode(const EncodeInput& input, const MessageMeta& meta, std::span<uint8_t> out,
                size_t* written, EncodeStats* stats = nullptr);
  // The same into *out, resized to the message (capacity reused).
  Status Encode(const EncodeInput& input, const MessageMeta& meta, std::vector<uint8_t>* out,
                EncodeStats* stats = nullptr);

  // Runs only the selection policy (same errors as Encode); Selection is in advanced.h.
  Status Select(const EncodeInput& input, Selection* out);

  // Exact size of the message that sending `cells` (any order) would produce without zstd, with
  // this encoder's quantisation. Allocates (a sorted copy).
  size_t EncodedSize(std::span<const int32_t> cells, int height, int width,
                     int compressed_channels) const;

 private:
  struct Impl;
  explicit Encoder(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// A message decoded onto the dense grid.
struct DenseMessage {
  MessageHeader header;
  core::Tensor
      features;       // C x H x W (C' x H x W when decoded without expanding channels); 0 off-mask
  core::Tensor mask;  // 1 x H x W, 1 where a cell was sent
};

// A message decoded as cells only, never materialising the grid.
struct SparseMessage {
  MessageHeader header;
  std::vector<int32_t> cells;  // k flat indices y * W + x, increasing
  std::vector<float> values;   // [k, channels] row-major
  int channels = 0;            // C' or, when expanded, C
  core::ConstMatrixMap matrix() const {
    return core::ConstMatrixMap(values.data(), static_cast<int64_t>(cells.size()), channels);
  }
  // The cells as a core sparse map (mask 1 at each), e.g. for core::WarpAffineSparse; valid
  // while this message is not modified.
  core::SparseMapView map() const {
    return {channels, header.height, header.width, cells, values.data(), {}};
  }
};

// Which channels a decode returns: the C' coded channels as sent, or expanded to C by the
// decoder's decompressor (DecoderOptions::compressor). C' == C decodes the same either way.
enum class Channels : uint8_t { kCoded, kExpanded };

// What one decode may allocate when the embedder sets nothing: above what the costliest message
// on the largest preset grid at C = 256 needs (DecodeBudget(48, 176, 256) = 43.3 MB), far below
// what a crafted header can claim.
inline constexpr size_t kDefaultDecodeBudget = size_t{64} << 20;

// The budget for a receiver that expects H x W maps of C channels: the bytes the costliest valid
// message of that shape needs (every cell, fp32 in a zstd body, C' = C, whichever decode and
// expansion costs most), about 5 * H * W * C * 4 bytes. Every valid message of that shape fits.
size_t DecodeBudget(int height, int width, int channels);

struct DecoderOptions {
  // C' -> C on the receiver; must be the decompressor matching the sender's compressor. Needed
  // only when expanding a message with C' < C. Not owned.
  const core::ChannelCompressor* compressor = nullptr;
  // The most one decode may allocate, all its buffers together: the decompressed body, the cells,
  // the coded and expanded values and the output (a 128-byte header can claim a 65535^3 map, a
  // 33 KB zstd body 1 GiB of values). The cost is computed from the header and a message over
  // it is refused (kResourceExhausted) before anything is allocated. Not charged: the zstd
  // context (~100 KB, once) and a 3x3 decompressor's own scratch.
  size_t max_decode_bytes = kDefaultDecodeBudget;
};

class Decoder {
 public:
  explicit Decoder(const DecoderOptions& options = {});
  ~Decoder();
  Decoder(const Decoder&) = delete;
  Decoder& operator=(const Decoder&) = delete;

  // Parses and validates the fixed header only (no checksum, no body): cheap, for routing.
  // Errors: kTruncated, kBadMagic, kUnsupportedVersion, kCorrupt (reserved bits or an
  // enumeration outside v1, empty grid, sizes inconsistent with the header), kOutOfRange
  // (k > H*W, C' > C).
  static StatusOr<MessageHeader> PeekHeader(std::span<const uint8_t> bytes);

  // Full decode. Besides PeekHeader's errors: kTruncated / kCorrupt (message shorter / longer
  // than its header says), kChecksumMismatch, kCorrupt (zstd frame invalid, index section
  // malformed, unsorted or duplicated cells, popcount != k, non-canonical varint, non-finite
  // values or int8 scales), kOutOfRange (a cell >= H*W), kFailedPrecondition (C' < C, kExpanded
  // asked and no compressor given), kShapeMismatch (decompressor does not map C' -> C),
  // kResourceExhausted (the decode would allocate more than max_decode_bytes, checked before the
  // checksum and before any allocation), kUnsupported (a zstd body that is
  // not exactly one zstd frame: two frames, a skippable frame). On error *out is unspecified.
  // C' == C is always decoded as identity (no decompressor needed).
  Status DecodeDense(std::span<const uint8_t> bytes, DenseMessage* out, Channels channels);
  Status DecodeSparse(std::span<const uint8_t> bytes, SparseMessage* out, Channels channels);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fadelink::codec
