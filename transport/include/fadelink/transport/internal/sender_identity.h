// Internal to the transport layer and its tests (not a stable API): binds a sample's sender id
// to the identity that wrote it when DDS-Security is on.
//
// PKI-DH (Fast DDS 2.9, src/cpp/security/authentication/PKIDH.cpp, adjust_participant_key and
// the handshake's "Bad participant_key's 47bits" check) makes a participant's GUID prefix begin
// with a 1 bit and the first 47 bits of SHA-256 over its certificate's subject (DER), and
// refuses a peer whose GUID does not carry its certificate's bits. So once authentication is
// required (governance: no unauthenticated participants), the writer GUID of every sample a
// reader gets names the certificate behind it, and a sample claiming sender id S is genuine only
// if its writer's prefix carries the bits of the subject S must hold.
//
// Not thread-safe: the participant holds its state mutex around Matches.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "fadelink/core/status.h"

namespace fadelink::transport::internal {

// The 6 leading bytes of the GUID prefix PKI-DH derives from a certificate whose subject is
// `subject` in OpenSSL's one-line form ("/C=DE/O=FadeLink/CN=vehicle_1", what `openssl x509
// -subject -nameopt compat` prints and what scripts/make-security.sh passes to -subj).
// kParseError names what is wrong with `subject`.
StatusOr<std::array<uint8_t, 6>> SubjectGuidBits(std::string_view subject);

class SenderIdentity {
 public:
  // `subject_of(sender)`: the subject sender id `sender` must hold; empty for an id no
  // identity may use.
  explicit SenderIdentity(std::function<std::string(uint32_t)> subject_of)
      : subject_of_(std::move(subject_of)) {}

  // Whether the writer whose GUID prefix begins with `prefix` (at least 6 bytes) may send as
  // `sender`. A subject that does not parse matches nothing. The bits of up to kCached senders
  // are kept (ids come from the network: beyond that they are recomputed, not stored).
  bool Matches(uint32_t sender, const uint8_t* prefix);

  static constexpr size_t kCached = 256;

 private:
  std::function<std::string(uint32_t)> subject_of_;
  std::map<uint32_t, std::optional<std::array<uint8_t, 6>>> bits_;  // nullopt: matches nothing
};

}  // namespace fadelink::transport::internal
