// Status and StatusOr<T>: how every FadeLink function that can fail on input reports it.
// A Status carries a code (for programs) and a message that says what was wrong and where
// (for people). Nothing in the libraries throws across its API or prints.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "fadelink/core/check.h"

namespace fadelink {

enum class StatusCode : int {
  kOk = 0,
  kInvalidArgument,     // a caller's argument or option is out of its domain
  kNotFound,            // a named file, tensor or key does not exist
  kIoError,             // the operating system refused a read, write or map
  kParseError,          // text (JSON, CLI, XML) that does not parse
  kTruncated,           // bytes end before the structure they describe does
  kBadMagic,            // bytes are not of the expected format at all
  kUnsupportedVersion,  // a format version this build cannot read
  kChecksumMismatch,    // bytes were altered in transit or on disk
  kOutOfRange,          // a count, index or offset exceeds its container
  kCorrupt,             // structurally inconsistent data (unsorted, duplicated, overlapping)
  kUnsupported,         // a valid request this build does not implement (e.g. dtype)
  kShapeMismatch,       // tensor shapes disagree with what the caller or model expects
  kFailedPrecondition,  // the object is not in a state that allows the call
  kResourceExhausted,   // a budget, buffer or queue is full
  kTimeout,             // an operation gave up waiting
  kUnavailable,         // a peer or service cannot be reached now
  kInternal,            // a bug or an unexpected failure of a dependency
};

// Stable lower-case name of a code ("truncated", "checksum_mismatch", ...).
std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "truncated: header needs 64 bytes, message has 12".
  std::string ToString() const;

  // Returns this status with `context` prepended to the message ("reading x.npy: ...").
  Status WithContext(std::string_view context) const;

  // Explicitly discards a status where ignoring it is intended.
  void IgnoreError() const {}

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status OkStatus() { return Status(); }

// Holds either a value or a non-OK Status. value() on an error is a programming error.
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT: implicit by design
    FADELINK_CHECK(!status_.ok(), "StatusOr constructed from an OK status without a value");
  }
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }

  T& value() & {
    FADELINK_CHECK(ok(), status_.ToString());
    return *value_;
  }
  const T& value() const& {
    FADELINK_CHECK(ok(), status_.ToString());
    return *value_;
  }
  T&& value() && {
    FADELINK_CHECK(ok(), status_.ToString());
    return std::move(*value_);
  }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace fadelink

// Returns early from the enclosing function when `expr` is not OK.
#define FADELINK_RETURN_IF_ERROR(expr)                   \
  do {                                                   \
    ::fadelink::Status fadelink_status_ = (expr);        \
    if (!fadelink_status_.ok()) return fadelink_status_; \
  } while (0)

#define FADELINK_CONCAT_INNER_(a, b) a##b
#define FADELINK_CONCAT_(a, b) FADELINK_CONCAT_INNER_(a, b)
// FADELINK_ASSIGN_OR_RETURN(auto x, MakeX()); assigns the value or returns the error.
#define FADELINK_ASSIGN_OR_RETURN(lhs, expr)                  \
  auto FADELINK_CONCAT_(fadelink_or_, __LINE__) = (expr);     \
  if (!FADELINK_CONCAT_(fadelink_or_, __LINE__).ok())         \
    return FADELINK_CONCAT_(fadelink_or_, __LINE__).status(); \
  lhs = std::move(FADELINK_CONCAT_(fadelink_or_, __LINE__)).value()
