#include "fadelink/transport/link_model.h"

#include <algorithm>
#include <cmath>

#include "fadelink/core/check.h"

namespace fadelink::transport {

namespace {
constexpr AccessCategory kAccessCategories[] = {AccessCategory::kBackground,
                                                AccessCategory::kBestEffort, AccessCategory::kVideo,
                                                AccessCategory::kVoice};
}  // namespace

EdcaParams OcbEdca(AccessCategory ac) {
  switch (ac) {
    case AccessCategory::kBackground:
      return {9, 15};
    case AccessCategory::kBestEffort:
      return {6, 15};
    case AccessCategory::kVideo:
      return {3, 7};
    case AccessCategory::kVoice:
      return {2, 3};
  }
  return {};
}

std::string_view AccessCategoryName(AccessCategory ac) {
  switch (ac) {
    case AccessCategory::kBackground:
      return "bk";
    case AccessCategory::kBestEffort:
      return "be";
    case AccessCategory::kVideo:
      return "vi";
    case AccessCategory::kVoice:
      return "vo";
  }
  return "unknown";
}

StatusOr<AccessCategory> AccessCategoryFromName(std::string_view name) {
  for (AccessCategory ac : kAccessCategories)
    if (name == AccessCategoryName(ac)) return ac;
  return Status(StatusCode::kInvalidArgument,
                "unknown access category '" + std::string(name) + "' (expected bk, be, vi or vo)");
}

int64_t LinkParams::ChannelAccessNs() const {
  if (!channel_access) return 0;
  const EdcaParams edca = OcbEdca(access_category);
  // AIFS + the mean of a backoff uniform on 0..CWmin slots, rounded to the nanosecond.
  return sifs_ns + edca.aifsn * slot_ns + (edca.cw_min * slot_ns + 1) / 2;
}

double LinkParams::CollisionProbability(size_t contenders) const {
  if (!channel_access || contenders == 0) return 0.0;
  const double slots = OcbEdca(access_category).cw_min + 1.0;
  return 1.0 - std::pow(1.0 - 1.0 / slots, static_cast<double>(contenders));
}

int64_t LinkParams::BitsPerSymbol() const {
  const double bits = rate_bps * static_cast<double>(symbol_ns) * 1e-9;
  return std::max<int64_t>(1, static_cast<int64_t>(std::floor(bits + 1e-9)));
}

int64_t FrameAirtimeNs(const LinkParams& params, uint32_t payload_bytes) {
  FADELINK_CHECK(payload_bytes <= params.max_frame_payload, "radio frame payload over the limit");
  const int64_t bits = 8 * (int64_t{payload_bytes} + params.frame_overhead_bytes);
  const int64_t n_dbps = params.BitsPerSymbol();
  const int64_t symbols = (bits + n_dbps - 1) / n_dbps;
  return params.ChannelAccessNs() + params.preamble_ns + params.signal_ns +
         symbols * params.symbol_ns;
}

AirCost CostOfDatagrams(const LinkParams& params, std::span<const uint32_t> datagram_bytes) {
  AirCost cost;
  const uint32_t max_payload = params.max_frame_payload;
  // Every full frame costs the same; compute it once.
  const int64_t full_frame_ns = FrameAirtimeNs(params, max_payload);
  for (uint32_t bytes : datagram_bytes) {
    cost.wire_bytes += bytes;
    const uint32_t full = bytes / max_payload;
    const uint32_t rest = bytes % max_payload;
    cost.frames += full + (rest > 0 ? 1 : 0);
    cost.airtime_ns +=
        int64_t{full} * full_frame_ns + (rest > 0 ? FrameAirtimeNs(params, rest) : 0);
  }
  // Airtime as bytes at R, rounded up so budgets compare conservatively.
  const double bytes = static_cast<double>(cost.airtime_ns) * params.rate_bps / 8e9;
  cost.on_air_bytes = static_cast<uint64_t>(std::ceil(bytes - 1e-6));
  return cost;
}

double RegularizedUpperGamma(double a, double x) {
  FADELINK_CHECK(a > 0 && x >= 0, "incomplete gamma outside its domain");
  if (x == 0) return 1.0;
  const double log_prefix = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1) {
    // Series for the lower function P, then Q = 1 - P.
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::fabs(term) < std::fabs(sum) * 1e-15) break;
    }
    return std::clamp(1.0 - sum * std::exp(log_prefix), 0.0, 1.0);
  }
  // Continued fraction for Q (modified Lentz).
  constexpr double kTiny = 1e-300;
  double b = x + 1 - a, c = 1 / kTiny, d = 1 / b, h = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1 / d;
    const double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1) < 1e-15) break;
  }
  return std::clamp(std::exp(log_prefix) * h, 0.0, 1.0);
}

double FrameSuccessProbability(const LinkParams& params, double distance_m) {
  if (!(distance_m <= params.range_m)) return 0.0;  // also rejects NaN
  if (!params.fading) return 1.0;
  const double m =
      distance_m < params.nakagami_switch_m ? params.nakagami_m_near : params.nakagami_m_far;
  const double rel = std::max(0.0, distance_m) / params.reference_distance_m;
  return RegularizedUpperGamma(m, m * std::pow(rel, params.path_loss_exponent));
}

namespace {
uint64_t Mix64(uint64_t key) {
  uint64_t z = key + 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}
}  // namespace

double UniformFromKey(uint64_t key) { return static_cast<double>(Mix64(key) >> 11) * 0x1.0p-53; }

LinkModel::LinkModel(const LinkParams& params, const Clock* clock)
    : params_(params), clock_(clock) {
  FADELINK_CHECK(clock != nullptr, "LinkModel needs a clock");
  FADELINK_CHECK(params.rate_bps > 0 && params.max_frame_payload > 0,
                 "link rate and frame size > 0");
}

size_t LinkModel::Occupy(int64_t sent_ns, int64_t airtime_ns) {
  // The channel serves transmissions in order, so starts grow along the queue: the ones still
  // waiting at sent_ns are its tail.
  while (!queued_starts_ns_.empty() && queued_starts_ns_.front() <= sent_ns)
    queued_starts_ns_.pop_front();
  const size_t contenders = queued_starts_ns_.size();
  const int64_t start = std::max(sent_ns, busy_until_ns_);
  busy_until_ns_ = start + airtime_ns;
  if (start > sent_ns) queued_starts_ns_.push_back(start);
  return contenders;
}

int64_t LinkModel::Transmit(int64_t sent_ns, const AirCost& cost) {
  Occupy(sent_ns, cost.airtime_ns);
  return busy_until_ns_;
}

LinkVerdict LinkModel::Receive(uint32_t sender, uint32_t receiver, uint32_t sequence,
                               int64_t sent_ns, double distance_m, const AirCost& cost) {
  LinkVerdict verdict;
  verdict.cost = cost;
  verdict.in_range = distance_m <= params_.range_m;
  if (!verdict.in_range) return verdict;
  verdict.queueing_ns = std::max<int64_t>(0, busy_until_ns_ - sent_ns);
  verdict.contenders = Occupy(sent_ns, cost.airtime_ns);
  verdict.arrival_ns = busy_until_ns_ + params_.processing_ns;
  // All frames must arrive: p_message = p_frame ^ frames for fading and for collisions, each
  // drawn once per (sender, receiver, seq) from its own key.
  const double frames = static_cast<double>(cost.frames);
  const double p_faded = std::pow(FrameSuccessProbability(params_, distance_m), frames);
  const double p_clear = std::pow(1.0 - params_.CollisionProbability(verdict.contenders), frames);
  verdict.success_probability = p_faded * p_clear;
  const uint64_t key =
      Mix64(Mix64(Mix64(params_.seed) ^ sender) ^ (uint64_t{receiver} << 32 | sequence));
  const bool survived_fading = UniformFromKey(key) < p_faded;
  verdict.collided = survived_fading && !(UniformFromKey(Mix64(key)) < p_clear);
  verdict.delivered = survived_fading && !verdict.collided;
  return verdict;
}

}  // namespace fadelink::transport
