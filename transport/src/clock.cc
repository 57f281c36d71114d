#include "fadelink/transport/clock.h"

#include <chrono>

namespace fadelink::transport {

int64_t SystemClock::NowNs() const {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

const SystemClock* SystemClock::Instance() {
  static const SystemClock* const clock = new SystemClock();
  return clock;
}

}  // namespace fadelink::transport
