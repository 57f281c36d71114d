// Index coding: which cells a message carries. The encoder writes whichever coding is smallest
// for the set; the decoder accepts only canonical, strictly increasing, in-range sets so that
// one set has one encoding per coding.
#include <bit>
#include <limits>
#include <string>

#include "codec_internal.h"

namespace fadelink::codec::internal {
namespace {

inline size_t VarintLen(uint32_t v) {
  // 1 + floor(log2(v) / 7) for v > 0; 1 byte for 0.
  return 1 + (v == 0 ? 0 : (31 - std::countl_zero(v)) / 7);
}

Status Corrupt(std::string message) { return Status(StatusCode::kCorrupt, std::move(message)); }

Status OutOfRange(int64_t cell, int64_t num_cells) {
  return Status(StatusCode::kOutOfRange, "cell index " + std::to_string(cell) +
                                             " outside the grid of " + std::to_string(num_cells) +
                                             " cells");
}

}  // namespace

size_t IndexBytes(IndexCoding coding, std::span<const int32_t> cells, int64_t num_cells) {
  const size_t k = cells.size();
  switch (coding) {
    case IndexCoding::kAll:
      return static_cast<int64_t>(k) == num_cells ? 0 : std::numeric_limits<size_t>::max();
    case IndexCoding::kBitmask:
      return static_cast<size_t>((num_cells + 7) / 8);
    case IndexCoding::kDeltaVarint: {
      size_t bytes = 0;
      uint32_t prev = 0;
      for (size_t i = 0; i < k; ++i) {
        const uint32_t c = static_cast<uint32_t>(cells[i]);
        bytes += VarintLen(i == 0 ? c : c - prev);
        prev = c;
      }
      return bytes;
    }
    case IndexCoding::kRawU16:
      return num_cells <= 65536 ? 2 * k : std::numeric_limits<size_t>::max();
    case IndexCoding::kRawU32:
      return 4 * k;
  }
  return std::numeric_limits<size_t>::max();
}

IndexCoding ChooseIndexCoding(std::span<const int32_t> cells, int64_t num_cells, size_t* bytes) {
  IndexCoding best = IndexCoding::kAll;
  size_t best_bytes = std::numeric_limits<size_t>::max();
  for (IndexCoding c : {IndexCoding::kAll, IndexCoding::kBitmask, IndexCoding::kDeltaVarint,
                        IndexCoding::kRawU16, IndexCoding::kRawU32}) {
    const size_t b = IndexBytes(c, cells, num_cells);
    if (b < best_bytes) {
      best = c;
      best_bytes = b;
    }
  }
  *bytes = best_bytes;
  return best;
}

void WriteIndex(IndexCoding coding, std::span<const int32_t> cells, int64_t num_cells,
                uint8_t* out) {
  switch (coding) {
    case IndexCoding::kAll:
      return;
    case IndexCoding::kBitmask: {
      std::memset(out, 0, static_cast<size_t>((num_cells + 7) / 8));
      for (int32_t c : cells) out[c >> 3] |= static_cast<uint8_t>(1u << (c & 7));
      return;
    }
    case IndexCoding::kDeltaVarint: {
      uint32_t prev = 0;
      for (size_t i = 0; i < cells.size(); ++i) {
        const uint32_t c = static_cast<uint32_t>(cells[i]);
        uint32_t v = i == 0 ? c : c - prev;
        prev = c;
        while (v >= 0x80) {
          *out++ = static_cast<uint8_t>(v | 0x80);
          v >>= 7;
        }
        *out++ = static_cast<uint8_t>(v);
      }
      return;
    }
    case IndexCoding::kRawU16:
      for (int32_t c : cells) {
        Put<uint16_t>(out, static_cast<uint16_t>(c));
        out += 2;
      }
      return;
    case IndexCoding::kRawU32:
      for (int32_t c : cells) {
        Put<uint32_t>(out, static_cast<uint32_t>(c));
        out += 4;
      }
      return;
  }
}

void IndexBytesRange(IndexCoding coding, int64_t k, int64_t num_cells, uint64_t* min_bytes,
                     uint64_t* max_bytes) {
  uint64_t lo = 1, hi = 0;  // empty range: not representable
  switch (coding) {
    case IndexCoding::kAll:
      if (k == num_cells) lo = hi = 0;
      break;
    case IndexCoding::kBitmask:
      lo = hi = static_cast<uint64_t>((num_cells + 7) / 8);
      break;
    case IndexCoding::kDeltaVarint:
      lo = static_cast<uint64_t>(k);
      hi = 5 * static_cast<uint64_t>(k);
      break;
    case IndexCoding::kRawU16:
      if (num_cells <= 65536) lo = hi = 2 * static_cast<uint64_t>(k);
      break;
    case IndexCoding::kRawU32:
      lo = hi = 4 * static_cast<uint64_t>(k);
      break;
  }
  *min_bytes = lo;
  *max_bytes = hi;
}

namespace {

// Raw codings share the order check: strictly increasing, last one in range.
Status CheckSorted(const int32_t* out, int64_t count, int64_t num_cells) {
  for (int64_t i = 1; i < count; ++i) {
    if (out[i] == out[i - 1])
      return Corrupt("cell " + std::to_string(out[i]) + " listed twice (position " +
                     std::to_string(i) + ")");
    if (out[i] < out[i - 1])
      return Corrupt("cells not increasing at position " + std::to_string(i) + ": " +
                     std::to_string(out[i - 1]) + " then " + std::to_string(out[i]));
  }
  for (int64_t i = 0; i < count; ++i)
    if (out[i] >= num_cells) return OutOfRange(out[i], num_cells);
  return OkStatus();
}

// The readers of each coding: `p` holds the n index bytes, `out` room for k cells.
Status ReadBitmask(const uint8_t* p, size_t n, int64_t k, int64_t num_cells, int32_t* out) {
  if (n != static_cast<size_t>((num_cells + 7) / 8)) return Corrupt("bitmask has the wrong size");
  if ((num_cells & 7) != 0 && (p[n - 1] >> (num_cells & 7)) != 0)
    return Corrupt("bitmask padding bits are set");
  int64_t found = 0;
  for (size_t byte = 0; byte < n; ++byte) {
    uint32_t bits = p[byte];
    while (bits != 0) {
      if (found == k)
        return Corrupt("bitmask has more than k = " + std::to_string(k) + " cells set");
      out[found++] = static_cast<int32_t>(byte * 8 + std::countr_zero(bits));
      bits &= bits - 1;
    }
  }
  if (found != k)
    return Corrupt("bitmask has " + std::to_string(found) +
                   " cells set, header says k = " + std::to_string(k));
  return OkStatus();
}

// One canonical LEB128 varint of at most 32 bits at p[*pos], for cell i of k.
Status ReadVarint(const uint8_t* p, size_t n, int64_t i, int64_t k, size_t* pos, uint64_t* v) {
  *v = 0;
  int shift = 0;
  for (;;) {
    if (*pos >= n)
      return Corrupt("delta index ends inside cell " + std::to_string(i) + " of " +
                     std::to_string(k));
    const uint8_t b = p[(*pos)++];
    if (shift == 28 && (b & 0xf0) != 0) return Corrupt("varint longer than 32 bits");
    *v |= static_cast<uint64_t>(b & 0x7f) << shift;
    if ((b & 0x80) == 0) {
      if (b == 0 && shift > 0) return Corrupt("non-canonical varint (trailing zero byte)");
      return OkStatus();
    }
    shift += 7;
  }
}

Status ReadDeltaVarint(const uint8_t* p, size_t n, int64_t k, int64_t num_cells, int32_t* out) {
  size_t pos = 0;
  int64_t prev = -1;
  for (int64_t i = 0; i < k; ++i) {
    uint64_t v = 0;
    FADELINK_RETURN_IF_ERROR(ReadVarint(p, n, i, k, &pos, &v));
    if (i > 0 && v == 0)
      return Corrupt("cell " + std::to_string(prev) + " listed twice (delta 0 at position " +
                     std::to_string(i) + ")");
    const int64_t cell = (i == 0 ? 0 : prev) + static_cast<int64_t>(v);
    if (cell >= num_cells) return OutOfRange(cell, num_cells);
    out[i] = static_cast<int32_t>(cell);
    prev = cell;
  }
  if (pos != n)
    return Corrupt("delta index has " + std::to_string(n - pos) + " bytes after the last cell");
  return OkStatus();
}

Status ReadRawU16(const uint8_t* p, size_t n, int64_t k, int64_t num_cells, int32_t* out) {
  if (n != 2 * static_cast<size_t>(k) || num_cells > 65536)
    return Corrupt("u16 index has the wrong size");
  for (int64_t i = 0; i < k; ++i) out[i] = Get<uint16_t>(p + 2 * i);
  return CheckSorted(out, k, num_cells);
}

Status ReadRawU32(const uint8_t* p, size_t n, int64_t k, int64_t num_cells, int32_t* out) {
  if (n != 4 * static_cast<size_t>(k)) return Corrupt("u32 index has the wrong size");
  for (int64_t i = 0; i < k; ++i) {
    const uint32_t c = Get<uint32_t>(p + 4 * i);
    if (c >= num_cells) return OutOfRange(c, num_cells);
    out[i] = static_cast<int32_t>(c);
  }
  return CheckSorted(out, k, num_cells);
}

}  // namespace

Status ReadIndex(IndexCoding coding, std::span<const uint8_t> in, int64_t k, int64_t num_cells,
                 std::vector<int32_t>* cells) {
  cells->resize(static_cast<size_t>(k));
  int32_t* out = cells->data();
  const uint8_t* p = in.data();
  const size_t n = in.size();
  switch (coding) {
    case IndexCoding::kAll:
      if (k != num_cells || n != 0) return Corrupt("'all' coding with k != H*W");
      for (int64_t i = 0; i < k; ++i) out[i] = static_cast<int32_t>(i);
      return OkStatus();
    case IndexCoding::kBitmask:
      return ReadBitmask(p, n, k, num_cells, out);
    case IndexCoding::kDeltaVarint:
      return ReadDeltaVarint(p, n, k, num_cells, out);
    case IndexCoding::kRawU16:
      return ReadRawU16(p, n, k, num_cells, out);
    case IndexCoding::kRawU32:
      return ReadRawU32(p, n, k, num_cells, out);
  }
  return Corrupt("unknown index coding");
}

}  // namespace fadelink::codec::internal
