// The DSRC / 802.11p link model applied on top of what DDS delivers (docs/transport.md).
//
// One broadcast channel of R bit/s shared by every sender in range. A message (the IP
// datagrams DDS sends for it, see WireModel in budget.h) is split into radio frames of at most
// 1,398 B payload. Each frame costs
//   airtime = 32 us preamble + 8 us signal + ceil(8 * (payload + 2 + 34) / N_DBPS) * 8 us
// where the OFDM symbol lasts 8 us (10 MHz channel) and carries N_DBPS = R * 8 us data bits
// (224 bits = 28 B at 28 Mbit/s). A receiver at distance d <= range gets a frame with the
// Nakagami-m probability Q(m, m * (d / d_ref)^alpha) (Q = regularised upper incomplete gamma:
// the chance that the faded SNR exceeds the decoding threshold, whose mean equals the threshold
// at d_ref); m = 1.5 below 80 m and 0.75 beyond (ns-3). A message is received only when all its
// frames are (broadcast has no retransmission). Beyond the range nothing is received.
// Channel access (EDCA, on by default): before each radio frame the sender waits AIFS[AC] =
// SIFS + AIFSN x slot and a random backoff of 0..CWmin slots (10 MHz OCB: slot 13 us, SIFS
// 32 us; the access category's AIFSN and CWmin from OcbEdca). Airtime, and so the budget and
// the share, count its mean: AIFS + CWmin / 2 slots, 207.5 us a frame for AC_BE. Two senders
// waiting for the channel at once collide when their backoffs end in the same slot: a frame
// that finds k other transmissions waiting for the channel is lost with probability
// 1 - (1 - 1 / (CWmin + 1))^k (a broadcast is not retried; an approximation: the waiting one
// it collides with is not also marked lost). channel_access = false is the
// PHY-only model (preamble, SIGNAL, symbols) kept for comparison.
// Latency = queueing behind earlier transmissions on the shared channel + airtime + processing.
//
// Deterministic: loss draws hash (seed, sender, receiver, sequence), so every process computes
// the same verdict for the same message; time comes from the injected Clock.
// Thread safety: LinkModel is not thread-safe; the Participant serialises calls.
#pragma once

#include <cstdint>
#include <deque>
#include <span>
#include <string_view>

#include "fadelink/core/status.h"
#include "fadelink/transport/clock.h"

namespace fadelink::transport {

// The 802.11 access categories a sender's queue can use.
enum class AccessCategory { kBackground, kBestEffort, kVideo, kVoice };

struct EdcaParams {
  int aifsn = 6;
  int cw_min = 15;  // slots: the backoff is drawn from 0..cw_min
};

// IEEE 802.11's default EDCA parameter set for an OCB channel (dot11OCBActivated, aCWmin 15):
// AC_BK AIFSN 9, CWmin 15; AC_BE 6, 15; AC_VI 3, 7; AC_VO 2, 3.
EdcaParams OcbEdca(AccessCategory ac);
// "bk", "be", "vi", "vo".
std::string_view AccessCategoryName(AccessCategory ac);
StatusOr<AccessCategory> AccessCategoryFromName(std::string_view name);

struct LinkParams {
  double rate_bps = 28e6;              // R: channel data rate (the mission's DSRC budget)
  double range_m = 70.0;               // delta: communication range
  uint32_t max_frame_payload = 1398;   // GeoNetworking payload limit per radio frame
  uint32_t frame_overhead_bytes = 36;  // 2 B service field + 34 B MAC header, per frame
  int64_t preamble_ns = 32'000;
  int64_t signal_ns = 8'000;
  int64_t symbol_ns = 8'000;        // OFDM symbol of a 10 MHz channel
  int64_t processing_ns = 100'000;  // receiver stack processing per message
  // Channel access (EDCA) per radio frame; false: the PHY-only cost.
  bool channel_access = true;
  AccessCategory access_category = AccessCategory::kBestEffort;
  int64_t slot_ns = 13'000;
  int64_t sifs_ns = 32'000;
  // Fading: per-frame success Q(m, m * (d / reference_distance_m)^path_loss_exponent).
  bool fading = true;
  double reference_distance_m = 200.0;
  double path_loss_exponent = 2.0;
  double nakagami_m_near = 1.5;
  double nakagami_m_far = 0.75;
  double nakagami_switch_m = 80.0;
  uint64_t seed = 1;

  // Data bits one OFDM symbol carries at rate_bps (at least 1).
  int64_t BitsPerSymbol() const;
  // Mean channel-access time before one radio frame: AIFS + CWmin / 2 slots (0 when off).
  int64_t ChannelAccessNs() const;
  // Probability that a frame finding `contenders` other transmissions queued collides.
  double CollisionProbability(size_t contenders) const;
};

// Airtime of one radio frame carrying `payload_bytes` (<= max_frame_payload), its channel
// access included.
int64_t FrameAirtimeNs(const LinkParams& params, uint32_t payload_bytes);

// What one message costs on the air.
struct AirCost {
  uint32_t frames = 0;
  int64_t airtime_ns = 0;
  uint64_t wire_bytes = 0;    // IP datagram bytes (what a packet capture shows)
  uint64_t on_air_bytes = 0;  // airtime expressed in bytes at R: ceil(airtime * R / 8)
};

// Splits each datagram into radio frames of <= max_frame_payload and sums their airtime.
AirCost CostOfDatagrams(const LinkParams& params, std::span<const uint32_t> datagram_bytes);

// Regularised upper incomplete gamma Q(a, x) = Gamma(a, x) / Gamma(a), a > 0, x >= 0.
double RegularizedUpperGamma(double a, double x);

// Per-frame success probability at distance d (0 beyond the range, 1 with fading off).
double FrameSuccessProbability(const LinkParams& params, double distance_m);

// A uniform double in [0, 1) from a 64-bit key (SplitMix64 finaliser): the model's only source
// of randomness, so the same key gives the same draw in every process.
double UniformFromKey(uint64_t key);

struct LinkVerdict {
  bool in_range = false;
  bool delivered = false;  // false: dropped by range or fading
  int64_t arrival_ns = 0;  // when the radio would hand the message up (sent + queue + air + proc)
  int64_t queueing_ns = 0;
  AirCost cost;
  double success_probability = 0.0;  // fading and collisions together
  size_t contenders = 0;             // other transmissions waiting when this one was sent
  bool collided = false;             // lost to a collision (it would have survived fading)
};

class LinkModel {
 public:
  // `clock` is not owned and must outlive the model.
  LinkModel(const LinkParams& params, const Clock* clock);

  const LinkParams& params() const { return params_; }

  // A transmission of this node: occupies the shared channel from max(sent_ns, busy) on.
  // Returns when the channel frees again.
  int64_t Transmit(int64_t sent_ns, const AirCost& cost);

  // A message from `sender` (sent at sent_ns by the sender's clock) that DDS delivered here.
  // Queues it on the channel behind earlier transmissions, draws fading loss and returns the
  // verdict. Out-of-range messages do not occupy this receiver's channel.
  LinkVerdict Receive(uint32_t sender, uint32_t receiver, uint32_t sequence, int64_t sent_ns,
                      double distance_m, const AirCost& cost);

  int64_t channel_busy_until_ns() const { return busy_until_ns_; }
  int64_t NowNs() const { return clock_->NowNs(); }

 private:
  LinkParams params_;
  const Clock* clock_;
  int64_t busy_until_ns_ = 0;
  // Start times of the transmissions waiting for the channel, oldest first: the contenders of
  // the next one.
  std::deque<int64_t> queued_starts_ns_;
  // Queues a transmission of `airtime_ns` sent at sent_ns; returns the contenders it met.
  size_t Occupy(int64_t sent_ns, int64_t airtime_ns);
};

}  // namespace fadelink::transport
