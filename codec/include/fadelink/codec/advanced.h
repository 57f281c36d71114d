// fadelink/codec/advanced.h: the codec's research internals, for experiments and training
// tools rather than embedders: the selection a policy makes, rate control on its own and the
// CBP curriculum. The embedder's API is codec.h.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "fadelink/codec/codec.h"
#include "fadelink/codec/wire_format.h"
#include "fadelink/core/status.h"

namespace fadelink::codec {

// The paper's curriculum: r(epoch) = r0 * gamma^floor(epoch / period); below `floor` it is 0
// (background sharing eliminated). Defaults are the paper's: 0.1, 0.8, every 5 epochs.
class CurriculumSchedule {
 public:
  CurriculumSchedule(float r0 = 0.1f, float gamma = 0.8f, int period_epochs = 5,
                     float floor = 1e-3f);
  float RatioAt(int epoch) const;  // epoch counts from 0
  float r0() const { return r0_; }
  float gamma() const { return gamma_; }
  int period_epochs() const { return period_; }
  float floor() const { return floor_; }

 private:
  float r0_, gamma_;
  int period_;
  float floor_;
};

// The policy's cells, best first. `ranking` may extend past `selected` (cells the policy would
// add next: rate control and CBP budget mode draw on it).
struct Selection {
  std::vector<int32_t> ranking;
  int64_t selected = 0;
};

// Rate control on its own: the largest prefix of `ranking` (at most max_k cells) whose message
// without zstd is <= budget bytes, header, index coding and checksum included. Binary search
// over k (the exact size is monotone in k); `scratch` is reused to sort prefixes.
struct RatePlan {
  int64_t k = 0;
  size_t bytes = 0;
  double ratio = 0.0;  // k / (H * W)
  IndexCoding index_coding = IndexCoding::kAll;
};
// kResourceExhausted when even k = 0 does not fit; kInvalidArgument on an empty grid.
StatusOr<RatePlan> PlanRate(std::span<const int32_t> ranking, int64_t max_k, int height, int width,
                            int compressed_channels, Quant quant, size_t budget,
                            std::vector<int32_t>* scratch);

}  // namespace fadelink::codec
