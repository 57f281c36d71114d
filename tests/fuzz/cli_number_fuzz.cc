// libFuzzer harness for the command line's number check (bench/cli/cli_options.h), which every
// numeric option of `fadelink` goes through. The first byte picks the option's type and range,
// the rest is the text. Whatever the check accepts must be a plain decimal number of that type
// in range, read back by strtoll / strtoull / strtod to the same value (no sign on an unsigned
// type, no hex, octal, NaN or infinity); whatever it refuses gets a message. The corpus
// (tests/fuzz/corpus/cli_number) keeps issue 19's cases: "-5" for an unsigned option, 2^64,
// "nan", trailing junk, empty text.
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <string>

#include "cli_options.h"

namespace {

bool Digits(const std::string& s, size_t from) {
  if (from >= s.size()) return false;
  for (size_t i = from; i < s.size(); ++i)
    if (s[i] < '0' || s[i] > '9') return false;
  return true;
}

template <typename T>
void Check(const std::string& text, T lo, T hi) {
  const std::string why = fadelink::cli::CheckNumber<T>(text, lo, hi);
  if (!why.empty()) {
    if (why.find("is not") == std::string::npos) std::abort();
    return;
  }
  errno = 0;
  char* end = nullptr;
  if constexpr (std::is_integral_v<T>) {
    if (!Digits(text, std::is_signed_v<T> && !text.empty() && text[0] == '-' ? 1 : 0)) std::abort();
    if constexpr (std::is_signed_v<T>) {
      const long long v = std::strtoll(text.c_str(), &end, 10);
      if (errno != 0 || v < lo || v > hi) std::abort();
    } else {
      const unsigned long long v = std::strtoull(text.c_str(), &end, 10);
      if (errno != 0 || v < lo || v > hi) std::abort();
    }
  } else {
    for (char c : text)
      if (c == 'x' || c == 'X' || c == 'n' || c == 'N' || c == 'i' || c == 'I') std::abort();
    const double v = std::strtod(text.c_str(), &end);
    if (!std::isfinite(v) || v < static_cast<double>(lo) || v > static_cast<double>(hi))
      std::abort();
  }
  if (end != text.c_str() + text.size()) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 8) {
    case 0:
      Check<size_t>(text, 0, std::numeric_limits<size_t>::max());
      break;
    case 1:
      Check<uint32_t>(text, 0, std::numeric_limits<uint32_t>::max());
      break;
    case 2:
      Check<int>(text, std::numeric_limits<int>::lowest(), std::numeric_limits<int>::max());
      break;
    case 3:
      Check<int64_t>(text, std::numeric_limits<int64_t>::lowest(),
                     std::numeric_limits<int64_t>::max());
      break;
    case 4:
      Check<int>(text, 0, 22);
      break;
    case 5:
      Check<float>(text, std::numeric_limits<float>::lowest(), std::numeric_limits<float>::max());
      break;
    case 6:
      Check<float>(text, 0.0f, 1.0f);
      break;
    case 7:
      Check<double>(text, std::numeric_limits<double>::lowest(),
                    std::numeric_limits<double>::max());
      break;
  }
  return 0;
}
