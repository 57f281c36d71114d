// FADELINK_CHECK: for programming errors only (a shape mismatch inside the library, a broken
// invariant). Input errors are returned as Status, never checked.
#pragma once

#include <string_view>

namespace fadelink::internal {
[[noreturn]] void CheckFailed(const char* file, int line, const char* condition,
                              std::string_view message);
inline std::string_view CheckMessage() { return {}; }
inline std::string_view CheckMessage(std::string_view message) { return message; }
}  // namespace fadelink::internal

#define FADELINK_CHECK(cond, ...)                                                         \
  do {                                                                                    \
    if (!(cond)) [[unlikely]]                                                             \
      ::fadelink::internal::CheckFailed(__FILE__, __LINE__, #cond,                        \
                                        ::fadelink::internal::CheckMessage(__VA_ARGS__)); \
  } while (0)
