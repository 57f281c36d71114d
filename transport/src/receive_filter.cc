#include "fadelink/transport/internal/receive_filter.h"

#include <fastdds/rtps/transport/ChainingTransport.h>
#include <fastdds/rtps/transport/ChainingTransportDescriptor.h>

#include <utility>

namespace fadelink::transport::internal {
namespace {

namespace frtps = eprosima::fastrtps::rtps;
namespace rtps = eprosima::fastdds::rtps;

class FilteredDescriptor : public rtps::ChainingTransportDescriptor {
 public:
  FilteredDescriptor(std::shared_ptr<rtps::TransportDescriptorInterface> low, ReceiveFilter filter)
      : ChainingTransportDescriptor(std::move(low)), filter_(std::move(filter)) {}
  rtps::TransportInterface* create_transport() const override;
  const ReceiveFilter& filter() const { return filter_; }

 private:
  ReceiveFilter filter_;
};

class Filtered : public rtps::ChainingTransport {
 public:
  explicit Filtered(const FilteredDescriptor& descriptor)
      : ChainingTransport(descriptor), configuration_(descriptor) {}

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
    if (!configuration_.filter()(receive_buffer, receive_buffer_size,
                                 static_cast<uint16_t>(local_locator.port))) {
      return;
    }
    next_receiver->OnDataReceived(receive_buffer, receive_buffer_size, local_locator,
                                  remote_locator);
  }

 private:
  FilteredDescriptor configuration_;
};

rtps::TransportInterface* FilteredDescriptor::create_transport() const {
  return new Filtered(*this);
}

}  // namespace

std::shared_ptr<rtps::TransportDescriptorInterface> FilteredTransport(
    std::shared_ptr<rtps::TransportDescriptorInterface> low, ReceiveFilter filter) {
  const uint32_t peers_range = low->maxInitialPeersRange;
  auto filtered = std::make_shared<FilteredDescriptor>(std::move(low), std::move(filter));
  filtered->maxInitialPeersRange = peers_range;
  return filtered;
}

}  // namespace fadelink::transport::internal
