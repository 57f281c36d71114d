// Rate control: the largest prefix of a ranking whose message fits a byte budget. The message
// size is monotone in k (payload grows; every index coding's size is non-decreasing when a cell
// is added, since a varint gap split in two never takes fewer bytes), so binary search is exact.
#include <algorithm>
#include <string>

#include "codec_internal.h"
#include "fadelink/codec/advanced.h"

namespace fadelink::codec {
namespace {

size_t SizeOfPrefix(std::span<const int32_t> ranking, int64_t k, int64_t cells,
                    int compressed_channels, Quant quant, std::vector<int32_t>* scratch,
                    IndexCoding* coding) {
  scratch->assign(ranking.begin(), ranking.begin() + k);
  std::sort(scratch->begin(), scratch->end());
  size_t index_bytes = 0;
  *coding = internal::ChooseIndexCoding(*scratch, cells, &index_bytes);
  return kHeaderSize + index_bytes + PayloadBytes(quant, k, compressed_channels) + kChecksumSize;
}

}  // namespace

StatusOr<RatePlan> PlanRate(std::span<const int32_t> ranking, int64_t max_k, int height, int width,
                            int compressed_channels, Quant quant, size_t budget,
                            std::vector<int32_t>* scratch) {
  const int64_t cells = int64_t{height} * width;
  if (height <= 0 || width <= 0 || compressed_channels <= 0)
    return Status(StatusCode::kInvalidArgument, "rate control on an empty grid");
  max_k = std::clamp<int64_t>(max_k, 0, static_cast<int64_t>(ranking.size()));
  RatePlan plan;
  plan.bytes =
      SizeOfPrefix(ranking, 0, cells, compressed_channels, quant, scratch, &plan.index_coding);
  if (plan.bytes > budget)
    return Status(StatusCode::kResourceExhausted, "byte budget " + std::to_string(budget) +
                                                      " is below the empty message (" +
                                                      std::to_string(plan.bytes) + " bytes)");
  IndexCoding coding;
  size_t bytes = SizeOfPrefix(ranking, max_k, cells, compressed_channels, quant, scratch, &coding);
  if (bytes <= budget) {
    plan = {max_k, bytes, 0.0, coding};
  } else {
    int64_t lo = 0, hi = max_k;  // size(lo) fits, size(hi) does not
    while (hi - lo > 1) {
      const int64_t mid = lo + (hi - lo) / 2;
      bytes = SizeOfPrefix(ranking, mid, cells, compressed_channels, quant, scratch, &coding);
      if (bytes <= budget) {
        lo = mid;
        plan = {mid, bytes, 0.0, coding};
      } else {
        hi = mid;
      }
    }
  }
  plan.ratio = static_cast<double>(plan.k) / static_cast<double>(cells);
  return plan;
}

}  // namespace fadelink::codec
