#include "fadelink/transport/security.h"

#include <array>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>

namespace fadelink::transport {
namespace {

// One file of the config, what it must look like, and its Fast DDS property.
struct SecurityFile {
  std::string_view what;  // for messages: "identity certificate"
  const std::string* path;
  std::string_view marker;    // text its first 4 KiB must contain
  std::string_view property;  // full Fast DDS property name
};

std::array<SecurityFile, 6> Files(const SecurityConfig& config) {
  return {{
      {"identity CA", &config.identity_ca, "-----BEGIN CERTIFICATE-----",
       "dds.sec.auth.builtin.PKI-DH.identity_ca"},
      {"identity certificate", &config.certificate, "-----BEGIN CERTIFICATE-----",
       "dds.sec.auth.builtin.PKI-DH.identity_certificate"},
      {"private key", &config.private_key, "PRIVATE KEY-----",
       "dds.sec.auth.builtin.PKI-DH.private_key"},
      {"permissions CA", &config.permissions_ca, "-----BEGIN CERTIFICATE-----",
       "dds.sec.access.builtin.Access-Permissions.permissions_ca"},
      {"governance document", &config.governance, "application/x-pkcs7-signature",
       "dds.sec.access.builtin.Access-Permissions.governance"},
      {"permissions document", &config.permissions, "application/x-pkcs7-signature",
       "dds.sec.access.builtin.Access-Permissions.permissions"},
  }};
}

Status CheckFile(const SecurityFile& file) {
  const std::string& path = *file.path;
  if (path.empty()) {
    return Status(StatusCode::kInvalidArgument,
                  "security is enabled but no " + std::string(file.what) + " file is given");
  }
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return Status(StatusCode::kNotFound,
                  std::string(file.what) + " file '" + path + "' does not exist");
  }
  std::ifstream in(path, std::ios::binary);
  std::string head(4096, '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  if (in.bad() || (in.fail() && !in.eof())) {
    return Status(StatusCode::kIoError,
                  std::string(file.what) + " file '" + path + "' cannot be read");
  }
  head.resize(static_cast<size_t>(in.gcount()));
  if (head.find(file.marker) == std::string::npos) {
    return Status(StatusCode::kParseError, std::string(file.what) + " file '" + path +
                                               "' has no '" + std::string(file.marker) +
                                               "' in its first 4 KiB (wrong file?)");
  }
  return OkStatus();
}

std::string FileUri(const std::string& path) {
  std::error_code ec;
  std::filesystem::path absolute = std::filesystem::absolute(path, ec);
  return "file://" + (ec ? path : absolute.lexically_normal().string());
}

void SetProperty(eprosima::fastrtps::rtps::PropertyPolicy& policy, std::string_view name,
                 std::string value) {
  for (auto& property : policy.properties()) {
    if (property.name() == name) {
      property.value() = std::move(value);
      return;
    }
  }
  policy.properties().emplace_back(std::string(name), std::move(value));
}

}  // namespace

SecurityConfig SecurityConfig::FromAgentDir(std::string_view dir) {
  const std::filesystem::path base(dir);
  SecurityConfig config;
  config.enabled = true;
  config.identity_ca = (base / "identity_ca.pem").string();
  config.permissions_ca = (base / "permissions_ca.pem").string();
  config.certificate = (base / "cert.pem").string();
  config.private_key = (base / "key.pem").string();
  config.governance = (base / "governance.p7s").string();
  config.permissions = (base / "permissions.p7s").string();
  return config;
}

std::string AgentSubject(std::string_view name) {
  return "/C=DE/O=FadeLink/CN=" + std::string(name);
}

Status ValidateSecurityConfig(const SecurityConfig& config) {
  if (!config.enabled) return OkStatus();
  for (const SecurityFile& file : Files(config)) {
    FADELINK_RETURN_IF_ERROR(CheckFile(file).WithContext("DDS-Security"));
  }
  return OkStatus();
}

Status ApplySecurity(const SecurityConfig& config,
                     eprosima::fastdds::dds::DomainParticipantQos& qos) {
  if (!config.enabled) return OkStatus();
  FADELINK_RETURN_IF_ERROR(ValidateSecurityConfig(config));
  auto& policy = qos.properties();
  SetProperty(policy, "dds.sec.auth.plugin", "builtin.PKI-DH");
  SetProperty(policy, "dds.sec.access.plugin", "builtin.Access-Permissions");
  SetProperty(policy, "dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
  for (const SecurityFile& file : Files(config)) {
    SetProperty(policy, file.property, FileUri(*file.path));
  }
  return OkStatus();
}

}  // namespace fadelink::transport
