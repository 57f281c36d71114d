// In-process participants for the transport tests: loopback UDP, no link model, status at
// 5 Hz, with what a test changes on top; and a record of what a receiver delivered.
#pragma once

#include <catch2/catch.hpp>
#include <functional>
#include <memory>
#include <mutex>
#include <vector>

#include "fadelink/transport/participant.h"

namespace fadelink::transport_test {

inline std::unique_ptr<transport::Participant> LoopbackParticipant(
    uint32_t id, int domain, const std::function<void(transport::ParticipantConfig&)>& edit = {}) {
  transport::ParticipantConfig c;
  c.agent_id = id;
  c.domain_id = domain;
  c.apply_link_model = false;
  c.status_rate_hz = 5;
  if (edit) edit(c);
  auto p = transport::Participant::Create(c);
  INFO(p.status().ToString());
  REQUIRE(p.ok());
  return std::move(p).value();
}

// The sequences of `sender`'s messages a receiver delivered, in delivery order.
class DeliveredLog {
 public:
  explicit DeliveredLog(uint32_t sender) : sender_(sender) {}
  // The callback to set as ParticipantConfig::on_message; `this` must outlive the participant.
  transport::ReceiveCallback Callback() {
    return [this](const transport::ReceivedBev& r) {
      std::lock_guard lock(mu_);
      if (r.header.sender == sender_) sequences_.push_back(r.header.sequence);
    };
  }
  std::vector<uint32_t> sequences() const {
    std::lock_guard lock(mu_);
    return sequences_;
  }

 private:
  const uint32_t sender_;
  mutable std::mutex mu_;
  std::vector<uint32_t> sequences_;
};

}  // namespace fadelink::transport_test
