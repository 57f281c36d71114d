#include "fadelink/core/status.h"

#include <catch2/catch.hpp>

namespace fadelink {
namespace {

StatusOr<int> ParsePositive(int v) {
  if (v <= 0) return Status(StatusCode::kInvalidArgument, "value must be positive");
  return v;
}

Status Chain(int v, int* out) {
  FADELINK_ASSIGN_OR_RETURN(*out, ParsePositive(v));
  return OkStatus();
}

TEST_CASE("Status carries code, message and context", "[core]") {
  Status s(StatusCode::kTruncated, "header needs 64 bytes, got 12");
  CHECK_FALSE(s.ok());
  CHECK(s.code() == StatusCode::kTruncated);
  CHECK(s.ToString() == "truncated: header needs 64 bytes, got 12");
  CHECK(s.WithContext("reading a.bin").message() == "reading a.bin: header needs 64 bytes, got 12");
  CHECK(OkStatus().ok());
  CHECK(OkStatus().ToString() == "ok");
}

TEST_CASE("StatusOr and the propagation macros", "[core]") {
  int out = 0;
  CHECK(Chain(5, &out).ok());
  CHECK(out == 5);
  Status bad = Chain(-1, &out);
  CHECK(bad.code() == StatusCode::kInvalidArgument);
  CHECK(out == 5);
  CHECK(StatusCodeName(StatusCode::kChecksumMismatch) == "checksum_mismatch");
}

}  // namespace
}  // namespace fadelink
