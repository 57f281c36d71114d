// The transport benchmark's baseline (bench/src/transport_bench.cc): a plain Fast DDS writer
// and reader of the same SparseBev type with the same network config, QoS profile and publish
// mode as a transport::Participant (config.domain_id, network, qos_file, bev_profile,
// flow_controller: ASYNCHRONOUS behind the same flow controller when set, else synchronous),
// on its own topic, with none of FadeLink's logic (no link model, budget, statistics or
// delivery thread). A measuring stick, not for production use.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>

#include "fadelink/core/status.h"
#include "fadelink/transport/participant.h"

namespace fadelink::bench {

class BareDdsEndpoint {
 public:
  // Called on Fast DDS's receive thread for every sample: sequence, sent_ns, take time, payload.
  using OnSample = std::function<void(uint32_t sequence, int64_t sent_ns, int64_t taken_ns,
                                      std::span<const uint8_t> payload)>;
  static StatusOr<std::unique_ptr<BareDdsEndpoint>> Create(
      const transport::ParticipantConfig& config, OnSample on_sample);
  ~BareDdsEndpoint();
  // Writes one sample stamped with the current time.
  Status Write(uint32_t sequence, std::span<const uint8_t> payload);
  // Remote readers / writers matched on the baseline topic.
  size_t MatchedReaders() const;
  size_t MatchedWriters() const;
  bool Flush(int64_t timeout_ns);

  struct Impl;

 private:
  explicit BareDdsEndpoint(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace fadelink::bench
