#include "fadelink/transport/testing/wire_tap.h"

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>

#include <algorithm>
#include <utility>

#include "fadelink/transport/internal/receive_filter.h"

namespace fadelink::transport {

void WireTap::HoldNext(uint32_t min_bytes) {
  std::lock_guard lock(mu_);
  mode_ = Mode::kHoldNext;
  hold_min_bytes_ = min_bytes;
  held_.reset();
}

std::optional<WireTap::Held> WireTap::Take() {
  std::lock_guard lock(mu_);
  std::optional<Held> out = std::move(held_);
  held_.reset();
  return out;
}

void WireTap::Release(std::vector<uint8_t> first) {
  std::lock_guard lock(mu_);
  first_ = std::move(first);
  mode_ = first_.empty() ? Mode::kPass : Mode::kWaitForFirst;
}

bool WireTap::passing() const {
  std::lock_guard lock(mu_);
  return mode_ == Mode::kPass;
}

std::map<uint16_t, WireTap::PortCount> WireTap::Counts() const {
  std::lock_guard lock(mu_);
  return counts_;
}

uint64_t WireTap::dropped() const {
  std::lock_guard lock(mu_);
  return dropped_;
}

void WireTap::ResetCounts() {
  std::lock_guard lock(mu_);
  counts_.clear();
  dropped_ = 0;
}

bool WireTap::OnReceive(const uint8_t* data, uint32_t size, uint16_t local_port) {
  std::lock_guard lock(mu_);
  PortCount& count = counts_[local_port];
  ++count.datagrams;
  count.bytes += size;
  // RTPS well-known ports: metatraffic unicast is 7400 + 250 d + 10 + 2 p (even), user unicast
  // 7400 + 250 d + 11 + 2 p (odd), so the parity tells data from discovery.
  if (mode_ == Mode::kPass || local_port % 2 == 0 || size < hold_min_bytes_) return false;
  switch (mode_) {
    case Mode::kHoldNext:
      held_ = Held{std::vector<uint8_t>(data, data + size), local_port};
      mode_ = Mode::kDropUntilRelease;
      return true;
    case Mode::kWaitForFirst:
      if (size == first_.size() && std::equal(first_.begin(), first_.end(), data)) {
        mode_ = Mode::kPass;
        return false;
      }
      [[fallthrough]];
    default:
      ++dropped_;
      return true;
  }
}

std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> MakeTappedUdpTransport(
    std::shared_ptr<WireTap> tap, const std::string& whitelist, uint32_t max_initial_peers_range,
    uint32_t socket_buffer_bytes) {
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->sendBufferSize = socket_buffer_bytes;
  udp->receiveBufferSize = socket_buffer_bytes;
  if (!whitelist.empty()) udp->interfaceWhiteList.push_back(whitelist);
  udp->maxInitialPeersRange = max_initial_peers_range;
  return internal::FilteredTransport(
      udp, [tap = std::move(tap)](const uint8_t* data, uint32_t size, uint16_t local_port) {
        return !tap->OnReceive(data, size, local_port);
      });
}

}  // namespace fadelink::transport
