// Internal to the transport layer (not a stable API): a Fast DDS transport that shows every
// received datagram to a filter before the RTPS stack sees it. Used by the product's sequence
// guard (sequence_guard.h) and the tests' wire tap (testing/wire_tap.h).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>

namespace eprosima::fastdds::rtps {
struct TransportDescriptorInterface;
}  // namespace eprosima::fastdds::rtps

namespace fadelink::transport::internal {

// Called on Fast DDS's receive threads with the datagram and the local port it arrived at;
// false drops it. Must be thread-safe.
using ReceiveFilter = std::function<bool(const uint8_t* data, uint32_t size, uint16_t local_port)>;

// `low` (a configured UDP descriptor) behind `filter`; sends are unchanged.
std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> FilteredTransport(
    std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> low,
    ReceiveFilter filter);

}  // namespace fadelink::transport::internal
