// DDS-Security for FadeLink participants with the plugins built into Debian's Fast DDS 2.9:
// builtin.PKI-DH (X.509 identities, ECDH key agreement), builtin.Access-Permissions (signed
// governance and per-agent permissions), builtin.AES-GCM-GMAC (encryption and signing).
//
// An agent's identity is one directory made by scripts/make-security.sh (docs/security.md):
//   identity_ca.pem  permissions_ca.pem  cert.pem  key.pem  governance.p7s  permissions.p7s
// What is protected is decided by governance.p7s, not by code: the script's default encrypts
// discovery, liveliness and every sample (AES-GCM, authenticated), and signs the submessage
// headers (GMAC), so a tampered packet fails its tag and is dropped before any reader sees it.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

#include "fadelink/core/status.h"

namespace eprosima::fastdds::dds {
class DomainParticipantQos;
}  // namespace eprosima::fastdds::dds

namespace fadelink::transport {

// Where one agent's security files are. Paths are plain file system paths (absolute or
// relative to the working directory); ApplySecurity turns them into the file: URIs Fast DDS
// expects. With enabled == false every other field is ignored and nothing is configured.
struct SecurityConfig {
  bool enabled = false;
  std::string identity_ca;     // PEM certificate of the CA that signs every agent's identity
  std::string permissions_ca;  // PEM certificate of the CA that signs governance/permissions
  std::string certificate;     // this agent's PEM certificate (signed by identity_ca)
  std::string private_key;     // this agent's unencrypted PEM private key
  std::string governance;      // S/MIME-signed governance document (governance.p7s)
  std::string permissions;     // S/MIME-signed permissions of this agent (permissions.p7s)
  // Which certificate may send as which sender id: the subject sender `id` must hold, in
  // OpenSSL's one-line form (AgentSubject), or empty for an id nobody may use. Set, a receiver
  // drops every BEV and status sample whose writer's authenticated identity is not its sender's
  // (AgentStats::identity_mismatch); unset, any authenticated agent may claim any id.
  std::function<std::string(uint32_t id)> sender_subject;

  // An enabled config naming the six files of an agent directory made by
  // scripts/make-security.sh (OUT/<agent>/). Does not touch the file system.
  static SecurityConfig FromAgentDir(std::string_view dir);
};

// The subject scripts/make-security.sh gives agent `name`'s certificate:
// "/C=DE/O=FadeLink/CN=<name>".
std::string AgentSubject(std::string_view name);

// Checks an enabled config before Fast DDS sees it, because Fast DDS only logs why a secure
// participant could not be created. Returns kInvalidArgument for an empty path, kNotFound
// naming the missing file, kIoError for an unreadable one and kParseError for a file that is
// not the expected PEM or S/MIME document (e.g. a key given as the certificate). It does not
// verify signatures or dates: an expired certificate passes here and fails authentication,
// exactly as it would for a remote peer. OK for a disabled config.
[[nodiscard]] Status ValidateSecurityConfig(const SecurityConfig& config);

// Validates `config` and adds the DDS-Security properties to qos.properties():
//   dds.sec.auth.plugin = builtin.PKI-DH        (+ identity_ca, identity_certificate, private_key)
//   dds.sec.access.plugin = builtin.Access-Permissions (+ permissions_ca, governance, permissions)
//   dds.sec.crypto.plugin = builtin.AES-GCM-GMAC
// Call it on the participant QoS before create_participant; a disabled config leaves `qos`
// unchanged. On error `qos` is unchanged too. Properties already present with the same name are
// replaced, so applying twice is harmless.
[[nodiscard]] Status ApplySecurity(const SecurityConfig& config,
                                   eprosima::fastdds::dds::DomainParticipantQos& qos);

// What DDS-Security changes on the wire, with the governance of scripts/make-security.sh (data
// ENCRYPT, metadata SIGN, rtps NONE) and AES-GCM-GMAC without origin authentication. Measured,
// not derived: tests/transport/security_test.cc checks both against captured datagrams and
// `fadelink bench security` prints the first.
struct SecurityOverhead {
  // Added to every UDP datagram carrying a sample (DATA) or a fragment of one (DATA_FRAG):
  // Fast DDS 2.9 encrypts each fragment's payload and wraps each submessage, so it does not
  // depend on the payload size or the number of readers (no per-receiver MACs). Excludes
  // UDP/IP headers. Heartbeats and acknacks grow too (signed), by a few tens of bytes.
  static constexpr uint32_t kBytesPerDatagram = 140;
  // Fast DDS reserves room for the worst-case security headers when it sizes fragments: a
  // secured writer's largest unfragmented sample and its fragments are this much smaller
  // (WireModel::FragmentSize() - 292), so a sample just below the plain limit takes one
  // more datagram when secured.
  static constexpr uint32_t kFragmentReserveBytes = 292;
};

// UDP payload bytes of a secured sample sent in `datagrams` datagrams, from the unsecured bytes
// of the same split (near a fragment boundary, split with the secured fragment size first).
constexpr uint64_t SecuredWireBytes(uint64_t unsecured_bytes, uint64_t datagrams) {
  return unsecured_bytes + datagrams * SecurityOverhead::kBytesPerDatagram;
}

}  // namespace fadelink::transport
