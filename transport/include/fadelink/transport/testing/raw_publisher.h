// Fault injection, not for the product's data path: writes arbitrary bytes as samples of the
// BEV topic (kBevTopic), so a test or a fault run can put what no well-behaved agent sends on
// the wire: undeserialisable CDR, well-formed samples claiming made-up sender ids. Receivers
// count what does not deserialise as malformed (AgentStats::malformed_rejected) and account
// the rest like any sample. Users: `fadelink inject` (agents/src/launcher/inject.cc, the garbage
// sender of fault runs) and the transport tests (tests/transport/peer_payload.h).
#pragma once

#include <cstdint>
#include <span>

#include "fadelink/core/status.h"
#include "fadelink/transport/participant.h"

namespace fadelink::transport {

class RawPublisher {
 public:
  // Writes through `participant`'s own BEV writer (its QoS profile, publish mode and flow
  // controller), bypassing its IDL conversion, share, budget and statistics. `participant`
  // must outlive this object. Thread safety: as Participant::Publish (the two are serialised).
  explicit RawPublisher(Participant& participant) : participant_(participant) {}

  // Publishes `cdr` verbatim (encapsulation header included) as one sample. kUnavailable when
  // the DDS write fails, e.g. for more bytes than the SparseBev type's bound.
  [[nodiscard]] Status Publish(std::span<const uint8_t> cdr);

 private:
  Participant& participant_;
};

}  // namespace fadelink::transport
