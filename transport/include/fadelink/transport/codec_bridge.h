// Glue between the codec and the transport: the DDS header fields from a codec message, the
// codec byte budget from the participant's share, and the receive-side validator that rejects
// anything that is not a well-formed codec message agreeing with its DDS header.
#pragma once

#include <array>
#include <span>

#include "fadelink/codec/codec.h"
#include "fadelink/transport/participant.h"

namespace fadelink::transport {

// x, y, z and roll / pitch / yaw (Z-Y-X) of a row-major 4x4 world-from-sensor matrix.
Pose PoseFromMatrix(const std::array<float, 16>& m);

// The SparseBev header fields for an encoded codec message (sender and sent time are set by
// Publish). The stamp is the codec's timestamp: the encode start.
BevHeader HeaderFromCodec(const codec::MessageHeader& h);

// Validator: codec::Decoder::PeekHeader must accept the payload, and its sender, sequence,
// grid size, channels and k must equal the DDS header's. `full` also runs a full sparse decode
// (checksum included) — costlier, for tests — allocating at most `max_decode_bytes` for it
// (codec::DecodeBudget of the maps the receiver expects).
Validator CodecValidator(bool full = false, size_t max_decode_bytes = codec::kDefaultDecodeBudget);

// Sets options->byte_budget to what the participant's current share allows.
void ApplyShare(const Participant& participant, codec::EncoderOptions* options);

}  // namespace fadelink::transport
