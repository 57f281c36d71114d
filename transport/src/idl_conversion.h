// Internal to the transport layer: between the participant's types (BevHeader, Pose) and the
// generated IDL types (idl/SparseBev.idl: SparseBev, AgentStatus), and the BEV topic's type
// support. The only file besides the Fast DDS glue that names a generated type.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "SparseBev.h"
#include "SparseBevPubSubTypes.h"
#include "fadelink/core/status.h"
#include "fadelink/transport/participant.h"

namespace fadelink::transport::internal {

// What the BEV topic's writer and reader exchange: the generated message, or raw CDR bytes
// written verbatim (RawPublisher, fault injection).
struct BevSample {
  fadelink::msg::SparseBev msg;
  std::span<const uint8_t> raw;
  bool use_raw = false;
};

// The SparseBev type support over BevSample. Deserialisation failures (malformed CDR from the
// network) are counted in `*failures`, not just dropped; `failures` must outlive the type.
class BevType final : public fadelink::msg::SparseBevPubSubType {
 public:
  explicit BevType(std::atomic<uint64_t>* failures) : failures_(failures) {}

  bool serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override;
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override;
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override;
  void* createData() override { return new BevSample(); }
  void deleteData(void* data) override { delete static_cast<BevSample*>(data); }

 private:
  std::atomic<uint64_t>* failures_;
};

int64_t ToNs(const fadelink::msg::Time& t);
fadelink::msg::Time FromNs(int64_t ns);

void ToIdl(const Pose& p, fadelink::msg::Pose3D* out);
Pose FromIdl(const fadelink::msg::Pose3D& p);

// Every header field into `m` (the payload is left as it is).
void ToIdl(const BevHeader& h, fadelink::msg::SparseBev* m);
// Checks what the transport itself relies on (payload bound, frame id length, stamp, a finite
// pose: kOutOfRange / kCorrupt) and fills `h`; the codec's validator checks the payload.
[[nodiscard]] Status FromIdl(const fadelink::msg::SparseBev& m, BevHeader* h);

// Serialised bytes of a sample: its CDR size plus the 4-byte encapsulation header.
uint64_t SampleBytes(const fadelink::msg::SparseBev& m);
// The bytes of a SparseBev sample with this frame id around an empty payload.
uint64_t FixedSampleBytes(const std::string& frame_id);
// The bytes of the largest status sample (kMaxNeighboursHeard neighbours) with this frame id.
uint64_t MaxStatusSampleBytes(const std::string& frame_id);

// One status message: what an agent announces about itself.
fadelink::msg::AgentStatus MakeStatus(int64_t stamp_ns, const std::string& frame_id,
                                      uint32_t sender, uint32_t sequence, const Pose& pose,
                                      double frame_rate_hz, std::vector<uint32_t> heard);

}  // namespace fadelink::transport::internal
