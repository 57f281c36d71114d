#include "fadelink/transport/testing/raw_publisher.h"

#include <mutex>
#include <string>

#include "../participant_impl.h"

namespace fadelink::transport {

using eprosima::fastrtps::types::ReturnCode_t;

Status Participant::Impl::WriteRaw(std::span<const uint8_t> cdr) {
  std::lock_guard<std::mutex> tx(tx_mu);
  internal::BevSample& s = tx_sample;
  s.raw = cdr;
  s.use_raw = true;
  const ReturnCode_t rc = bev_writer->write(&s, eprosima::fastdds::dds::HANDLE_NIL);
  s.use_raw = false;
  s.raw = {};
  if (rc != ReturnCode_t::RETCODE_OK) {
    return Status(StatusCode::kUnavailable, "RawPublisher: write returned " + std::to_string(rc()));
  }
  return OkStatus();
}

Status RawPublisher::Publish(std::span<const uint8_t> cdr) {
  return participant_.impl_->WriteRaw(cdr);
}

}  // namespace fadelink::transport
