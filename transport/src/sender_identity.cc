#include "fadelink/transport/internal/sender_identity.h"

#include <openssl/evp.h>
#include <openssl/x509.h>

#include <cstring>
#include <memory>

namespace fadelink::transport::internal {

StatusOr<std::array<uint8_t, 6>> SubjectGuidBits(std::string_view subject) {
  const auto bad = [&](const std::string& why) {
    return Status(StatusCode::kParseError,
                  "certificate subject '" + std::string(subject) + "': " + why);
  };
  if (subject.empty() || subject.front() != '/') return bad("does not start with '/'");
  std::unique_ptr<X509_NAME, decltype(&X509_NAME_free)> name(X509_NAME_new(), &X509_NAME_free);
  if (!name) return Status(StatusCode::kInternal, "OpenSSL cannot allocate an X509_NAME");
  // "/K=V/K=V...": the form openssl -subj reads, so the same entries in the same order and
  // string types (OpenSSL's default mask) give the certificate's DER.
  size_t pos = 1;
  while (pos <= subject.size()) {
    const size_t end = std::min(subject.find('/', pos), subject.size());
    const std::string_view entry = subject.substr(pos, end - pos);
    const size_t eq = entry.find('=');
    if (eq == std::string_view::npos || eq == 0 || eq + 1 == entry.size())
      return bad("entry '" + std::string(entry) + "' is not KEY=VALUE");
    const std::string key(entry.substr(0, eq)), value(entry.substr(eq + 1));
    if (X509_NAME_add_entry_by_txt(name.get(), key.c_str(), MBSTRING_ASC,
                                   reinterpret_cast<const unsigned char*>(value.c_str()), -1, -1,
                                   0) != 1)
      return bad("OpenSSL does not accept '" + std::string(entry) + "'");
    pos = end + 1;
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (X509_NAME_digest(name.get(), EVP_sha256(), md, &length) != 1 || length < 6)
    return Status(StatusCode::kInternal, "OpenSSL cannot hash a certificate subject");
  // As PKI-DH's adjust_participant_key: a 1 bit, then the digest's first 47 bits.
  std::array<uint8_t, 6> bits;
  bits[0] = static_cast<uint8_t>(0x80 | (md[0] >> 1));
  for (int i = 1; i < 6; ++i) bits[i] = static_cast<uint8_t>((md[i - 1] << 7) | (md[i] >> 1));
  return bits;
}

bool SenderIdentity::Matches(uint32_t sender, const uint8_t* prefix) {
  auto it = bits_.find(sender);
  std::optional<std::array<uint8_t, 6>> bits;
  if (it != bits_.end()) {
    bits = it->second;
  } else {
    const std::string subject = subject_of_ ? subject_of_(sender) : std::string();
    if (!subject.empty()) {
      StatusOr<std::array<uint8_t, 6>> computed = SubjectGuidBits(subject);
      if (computed.ok()) bits = *computed;
    }
    if (bits_.size() < kCached) bits_.emplace(sender, bits);
  }
  return bits && std::memcmp(bits->data(), prefix, bits->size()) == 0;
}

}  // namespace fadelink::transport::internal
