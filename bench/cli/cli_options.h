// How every option of the `fadelink` command is registered: AddOption wraps CLI11's add_option
// and, for a number (or an optional or a list of numbers), adds one check of the text against
// the values the option allows. CLI11 alone takes "-5" for an unsigned option (strtoull wraps it
// to 2^64 - 5), clamps values beyond 64 bits to the largest, reads "nan", "inf", hex and octal,
// and sets an empty value to 0. The check refuses all of these with one line naming the option
// and the range, e.g. "--budget: '-5' is not an integer in [0, 18446744073709551615]".
#pragma once

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <system_error>
#include <type_traits>
#include <vector>

namespace fadelink::cli {

namespace internal {
template <typename T>
struct Element {
  using type = T;
};
template <typename T>
struct Element<std::optional<T>> {
  using type = T;
};
template <typename T, typename A>
struct Element<std::vector<T, A>> {
  using type = T;
};
template <typename T>
inline constexpr bool kIsNumber = std::is_arithmetic_v<typename Element<T>::type> &&
                                  !std::is_same_v<typename Element<T>::type, bool>;

template <typename T>
std::string Text(T v) {
  if constexpr (std::is_integral_v<T>) {
    return std::to_string(v);
  } else {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g", static_cast<double>(v));
    return buf;
  }
}
}  // namespace internal

// "" when `text` is a plain decimal number (no sign on an unsigned type, no hex, no NaN or
// infinity, nothing after it) of type T in [lo, hi]; otherwise why not, for the message.
template <typename T>
std::string CheckNumber(const std::string& text, T lo, T hi) {
  const char* b = text.data();
  const char* e = b + text.size();
  bool ok = false, in_range = false;
  if constexpr (std::is_integral_v<T>) {
    using Wide = std::conditional_t<std::is_signed_v<T>, long long, unsigned long long>;
    Wide v = 0;
    const auto r = std::from_chars(b, e, v, 10);
    ok = !text.empty() && r.ec == std::errc() && r.ptr == e;
    if (r.ec == std::errc::result_out_of_range && r.ptr == e)
      ok = true;  // in_range stays false
    else
      in_range = ok && v >= static_cast<Wide>(lo) && v <= static_cast<Wide>(hi);
  } else {
    double v = 0;
    const auto r = std::from_chars(b, e, v, std::chars_format::general);
    ok = !text.empty() && r.ec == std::errc() && r.ptr == e && std::isfinite(v);
    if (r.ec == std::errc::result_out_of_range && r.ptr == e)
      ok = true;  // beyond double
    else
      in_range = ok && v >= static_cast<double>(lo) && v <= static_cast<double>(hi);
  }
  if (ok && in_range) return "";
  return "'" + text + "' is not " + (std::is_integral_v<T> ? "an integer" : "a number") + " in [" +
         internal::Text(lo) + ", " + internal::Text(hi) + "]";
}

// add_option with, for numbers, the check above over [lo, hi] (default: all that the type holds;
// for a list, each element). Returns the option for chaining (->required(),
// ->capture_default_str()).
template <typename T>
CLI::Option* AddOption(CLI::App* app, const std::string& name, T& value,
                       const std::string& help = "",
                       typename internal::Element<T>::type lo =
                           std::numeric_limits<typename internal::Element<T>::type>::lowest(),
                       typename internal::Element<T>::type hi =
                           std::numeric_limits<typename internal::Element<T>::type>::max()) {
  CLI::Option* option = app->add_option(name, value, help);
  if constexpr (internal::kIsNumber<T>) {
    using E = typename internal::Element<T>::type;
    const bool full = lo == std::numeric_limits<E>::lowest() && hi == std::numeric_limits<E>::max();
    // The help shows a narrower range; the type's own needs no words.
    const std::string range =
        full ? "" : "in [" + internal::Text(lo) + ", " + internal::Text(hi) + "]";
    option->check(
        CLI::Validator([lo, hi](const std::string& text) { return CheckNumber<E>(text, lo, hi); },
                       range, "number range"));
  }
  return option;
}

}  // namespace fadelink::cli
