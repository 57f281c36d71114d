#include "fadelink/transport/testing/wire_tap.h"

#include <fastdds/rtps/transport/ChainingTransport.h>
#include <fastdds/rtps/transport/ChainingTransportDescriptor.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>

#include <algorithm>
#include <utility>

namespace fadelink::transport {
namespace {

namespace frtps = eprosima::fastrtps::rtps;
namespace rtps = eprosima::fastdds::rtps;

class TappedDescriptor : public rtps::ChainingTransportDescriptor {
 public:
  TappedDescriptor(std::shared_ptr<rtps::TransportDescriptorInterface> low,
                   std::shared_ptr<WireTap> tap)
      : ChainingTransportDescriptor(std::move(low)), tap_(std::move(tap)) {}
  rtps::TransportInterface* create_transport() const override;
  const std::shared_ptr<WireTap>& tap() const { return tap_; }

 private:
  std::shared_ptr<WireTap> tap_;
};

class TappedTransport : public rtps::ChainingTransport {
 public:
  explicit TappedTransport(const TappedDescriptor& descriptor)
      : ChainingTransport(descriptor), configuration_(descriptor), tap_(descriptor.tap()) {}

  rtps::TransportDescriptorInterface* get_configuration() override { return &configuration_; }

  bool send(frtps::SenderResource* low_sender_resource, const frtps::octet* send_buffer,
            uint32_t send_buffer_size, frtps::LocatorsIterator* destination_locators_begin,
            frtps::LocatorsIterator* destination_locators_end,
            const std::chrono::steady_clock::time_point& timeout) override {
    return low_sender_resource->send(send_buffer, send_buffer_size, destination_locators_begin,
                                     destination_locators_end, timeout);
  }

  void receive(rtps::TransportReceiverInterface* next_receiver, const frtps::octet* receive_buffer,
               uint32_t receive_buffer_size, const frtps::Locator_t& local_locator,
               const frtps::Locator_t& remote_locator) override {
    if (tap_->OnReceive(receive_buffer, receive_buffer_size,
                        static_cast<uint16_t>(local_locator.port))) {
      return;
    }
    next_receiver->OnDataReceived(receive_buffer, receive_buffer_size, local_locator,
                                  remote_locator);
  }

 private:
  TappedDescriptor configuration_;
  std::shared_ptr<WireTap> tap_;
};

rtps::TransportInterface* TappedDescriptor::create_transport() const {
  return new TappedTransport(*this);
}

}  // namespace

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

std::shared_ptr<rtps::TransportDescriptorInterface> MakeTappedUdpTransport(
    std::shared_ptr<WireTap> tap, const std::string& whitelist, uint32_t max_initial_peers_range,
    uint32_t socket_buffer_bytes) {
  auto udp = std::make_shared<rtps::UDPv4TransportDescriptor>();
  udp->sendBufferSize = socket_buffer_bytes;
  udp->receiveBufferSize = socket_buffer_bytes;
  if (!whitelist.empty()) udp->interfaceWhiteList.push_back(whitelist);
  udp->maxInitialPeersRange = max_initial_peers_range;
  auto tapped = std::make_shared<TappedDescriptor>(udp, std::move(tap));
  tapped->maxInitialPeersRange = max_initial_peers_range;
  return tapped;
}

}  // namespace fadelink::transport
