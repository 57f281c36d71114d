// The suites' timing helpers: one median, percentiles from transport's stats (nearest rank),
// this thread's CPU clock and a per-call timer. Wall time on a shared machine includes waiting
// for a core; the thread's CPU time does not, so suites report both where it matters.
#pragma once

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <vector>

#include "fadelink/transport/stats.h"

namespace fadelink::bench {

// The upper median (element n / 2 of the sorted values); 0 when empty.
inline double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Nearest-rank percentile (0 < q <= 1) of samples in ns; 0 when empty.
inline double Percentile(std::vector<int64_t> samples_ns, double q) {
  return static_cast<double>(transport::Percentile(samples_ns, q));
}

// CPU time of the calling thread, in seconds.
inline double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + ts.tv_nsec * 1e-9;
}

inline double SecondsSince(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// The median wall time of `iters` calls of fn, in microseconds.
template <typename F>
double MedianUs(int iters, F&& fn) {
  std::vector<double> t(static_cast<size_t>(iters));
  for (double& us : t) {
    const auto start = std::chrono::steady_clock::now();
    fn();
    us = SecondsSince(start) * 1e6;
  }
  return Median(std::move(t));
}

}  // namespace fadelink::bench
