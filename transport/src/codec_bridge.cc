#include "fadelink/transport/codec_bridge.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

namespace fadelink::transport {

Pose PoseFromMatrix(const std::array<float, 16>& m) {
  Pose p;
  p.x = m[3], p.y = m[7], p.z = m[11];
  // R = Rz(yaw) * Ry(pitch) * Rx(roll).
  p.pitch = std::asin(std::clamp(-static_cast<double>(m[8]), -1.0, 1.0));
  p.roll = std::atan2(m[9], m[10]);
  p.yaw = std::atan2(m[4], m[0]);
  return p;
}

BevHeader HeaderFromCodec(const codec::MessageHeader& h) {
  BevHeader b;
  b.stamp_ns = h.meta.stamp_ns;
  b.sequence = h.meta.sequence;
  b.pose = PoseFromMatrix(h.meta.pose);
  b.grid = h.meta.grid;
  b.codec.format_version = h.version;
  b.codec.channels = static_cast<uint16_t>(h.channels);
  b.codec.compressed_channels = static_cast<uint16_t>(h.compressed_channels);
  b.codec.dtype = static_cast<uint8_t>(h.quant);
  b.codec.policy = static_cast<uint8_t>(h.policy);
  b.codec.k = static_cast<uint32_t>(h.k);
  return b;
}

Validator CodecValidator(bool full, size_t max_decode_bytes) {
  // One decoder per validator; validators run one at a time (participant.h).
  codec::DecoderOptions options;
  options.max_decode_bytes = max_decode_bytes;
  auto decoder = std::make_shared<codec::Decoder>(options);
  auto sparse = std::make_shared<codec::SparseMessage>();
  return [decoder, sparse, full](const BevHeader& dds, std::span<const uint8_t> payload) -> Status {
    StatusOr<codec::MessageHeader> peek = codec::Decoder::PeekHeader(payload);
    if (!peek.ok()) return peek.status().WithContext("SparseBev payload");
    const codec::MessageHeader& h = *peek;
    if (h.meta.sender != dds.sender || h.meta.sequence != dds.sequence) {
      return Status(StatusCode::kCorrupt,
                    "SparseBev: codec sender/sequence " + std::to_string(h.meta.sender) + "/" +
                        std::to_string(h.meta.sequence) + " disagree with the DDS header " +
                        std::to_string(dds.sender) + "/" + std::to_string(dds.sequence));
    }
    if (h.channels != dds.codec.channels ||
        h.compressed_channels != dds.codec.compressed_channels ||
        h.k != static_cast<int64_t>(dds.codec.k) ||
        static_cast<uint8_t>(h.quant) != dds.codec.dtype) {
      return Status(StatusCode::kCorrupt, "SparseBev: codec fields disagree with the DDS header");
    }
    if (h.total_bytes() != payload.size()) {
      return Status(StatusCode::kCorrupt,
                    "SparseBev: codec message of " + std::to_string(h.total_bytes()) +
                        " B in a payload of " + std::to_string(payload.size()) + " B");
    }
    if (full) return decoder->DecodeSparse(payload, sparse.get(), codec::Channels::kCoded);
    return OkStatus();
  };
}

void ApplyShare(const Participant& participant, codec::EncoderOptions* options) {
  options->byte_budget = static_cast<size_t>(participant.CodecByteBudget());
}

}  // namespace fadelink::transport
