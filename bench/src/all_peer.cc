// `bench all`'s own measurements: the memory-bandwidth floor the codec is held to, and the
// FadeLink side of the PyTorch comparison (bench/python/codec_peer.py runs the other side).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <string>
#include <vector>

#include "all_bench.h"
#include "fadelink/codec/codec.h"
#include "fadelink/model/compressor.h"
#include "timing.h"

namespace fadelink::bench {
namespace {

using json = AllJson;
using Clock = std::chrono::steady_clock;

// Memory-bandwidth floor, measured in this process: the fastest any codec stage that must touch
// every byte of its input (or output) can go on one core.

struct MemoryFloor {
  // At the dense OPV2V map's size (256 x 48 x 176 fp32 = 8.65 MB), buffers reused as the codec
  // reuses its own (cache-resident where the cache holds them): the floor the codec is held to.
  double memcpy_gbps = 0, read_gbps = 0, fill_gbps = 0;
  size_t bytes = 0;
  // Over buffers far beyond the last-level cache: DRAM bandwidth.
  double dram_memcpy_gbps = 0, dram_read_gbps = 0, dram_fill_gbps = 0;
  size_t dram_bytes = 0;
};

struct Bandwidths {
  double memcpy_gbps, read_gbps, fill_gbps;
};

Bandwidths MeasureBandwidths(size_t bytes, int reps) {
  const size_t n = bytes / sizeof(float);
  std::vector<float> a(n, 1.0f), b(n, 0.0f);
  auto best = [&](auto&& fn) {
    double best_s = 1e30;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = Clock::now();
      fn();
      best_s = std::min(best_s, SecondsSince(t0));
    }
    return static_cast<double>(bytes) / best_s / 1e9;
  };
  Bandwidths out{};
  out.memcpy_gbps = best([&] { std::memcpy(b.data(), a.data(), bytes); });
  volatile float sink = 0;
  out.read_gbps = best([&] {
    float acc[16] = {};
    for (size_t i = 0; i + 16 <= n; i += 16) {
      for (int j = 0; j < 16; ++j) acc[j] += a[i + j];
    }
    sink = std::accumulate(acc, acc + 16, 0.0f);
  });
  out.fill_gbps = best([&] { std::memset(b.data(), 0, bytes); });
  (void)sink;
  return out;
}

MemoryFloor MeasureFloor(bool quick) {
  MemoryFloor f;
  f.bytes = size_t{256} * 48 * 176 * sizeof(float);
  const Bandwidths hot = MeasureBandwidths(f.bytes, quick ? 20 : 60);
  f.memcpy_gbps = hot.memcpy_gbps;
  f.read_gbps = hot.read_gbps;
  f.fill_gbps = hot.fill_gbps;
  f.dram_bytes = size_t{quick ? 128u : 256u} << 20;
  const Bandwidths dram = MeasureBandwidths(f.dram_bytes, quick ? 2 : 3);
  f.dram_memcpy_gbps = dram.memcpy_gbps;
  f.dram_read_gbps = dram.read_gbps;
  f.dram_fill_gbps = dram.fill_gbps;
  return f;
}

// FadeLink's side of the PyTorch comparison: exactly the peer's pipeline (top-k selection on a
// given confidence, gather, 1x1 compression 256 -> 16, fp16; decode: fp16 -> fp32, 1x1 back to
// 256, scatter onto the dense grid), timed in this process on one thread.

struct PeerShape {
  const char* name;
  int c, h, w;
};
const PeerShape kPeerShapes[] = {{"opv2v", 256, 48, 176}, {"dair", 256, 50, 126}};
const float kPeerRatios[] = {0.01f, 0.05f, 0.10f};

uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
float Unit(uint64_t i, uint64_t seed) {  // [0, 1)
  return static_cast<float>(Mix(i * 0x100000001B3ull + seed) >> 40) * (1.0f / 16777216.0f);
}

std::vector<json> TimeFadeLinkPipeline(int reps) {
  std::vector<json> out;
  for (const PeerShape& s : kPeerShapes) {
    core::Tensor features(s.c, s.h, s.w), confidence(1, s.h, s.w);
    for (int64_t i = 0; i < features.size(); ++i) features.data()[i] = 4.0f * Unit(i, 1) - 2.0f;
    for (int64_t i = 0; i < confidence.size(); ++i) confidence.data()[i] = Unit(i, 2);
    core::RowMatrixXf enc(16, s.c), dec(s.c, 16);
    for (int64_t i = 0; i < enc.size(); ++i) enc.data()[i] = (Unit(i, 3) - 0.5f) * 0.125f;
    for (int64_t i = 0; i < dec.size(); ++i) dec.data()[i] = (Unit(i, 4) - 0.5f) * 0.5f;
    auto comp = model::LinearCompressor::FromWeights(enc, Eigen::VectorXf::Zero(16), dec,
                                                     Eigen::VectorXf::Zero(s.c));
    if (!comp.ok()) continue;
    core::BevGrid grid;
    grid.x_min = -0.8f * s.w;
    grid.x_max = 0.8f * s.w;
    grid.y_min = -0.8f * s.h;
    grid.y_max = 0.8f * s.h;
    codec::MessageMeta meta;
    meta.grid = grid;
    codec::Decoder decoder(codec::DecoderOptions{comp.value().get()});
    codec::DenseMessage dense;
    codec::SparseMessage sparse;
    std::vector<uint8_t> msg;
    for (float r : kPeerRatios) {
      codec::EncoderOptions o;
      o.policy = codec::Policy::kTopK;
      o.ratio = r;
      o.quant = codec::Quant::kFp16;
      o.compressor = comp.value().get();
      auto encoder = codec::Encoder::Create(o);
      if (!encoder.ok()) continue;
      codec::EncodeInput in{features, confidence, {}, {}, {}};
      codec::EncodeStats stats;
      std::vector<double> te, td, ts;
      bool ok = true;
      for (int i = 0; i < reps + 5 && ok; ++i) {
        auto t0 = Clock::now();
        ok = encoder.value()->Encode(in, meta, &msg, &stats).ok();
        const double e = SecondsSince(t0) * 1e6;
        t0 = Clock::now();
        ok = ok && decoder.DecodeDense(msg, &dense, codec::Channels::kExpanded).ok();
        const double d = SecondsSince(t0) * 1e6;
        t0 = Clock::now();
        ok = ok && decoder.DecodeSparse(msg, &sparse, codec::Channels::kExpanded).ok();
        const double sp = SecondsSince(t0) * 1e6;
        if (i >= 5) {
          te.push_back(e);
          td.push_back(d);
          ts.push_back(sp);
        }
      }
      if (!ok) continue;
      out.push_back({{"suite", "peer"},
                     {"kind", "fadelink"},
                     {"shape", s.name},
                     {"c", s.c},
                     {"h", s.h},
                     {"w", s.w},
                     {"ratio", r},
                     {"k", stats.k},
                     {"bytes", msg.size()},
                     {"threads", 1},
                     {"reps", reps},
                     {"encode_us", Median(te)},
                     {"decode_dense_us", Median(td)},
                     {"decode_sparse_us", Median(ts)}});
    }
  }
  return out;
}

}  // namespace

AllJson MeasureMemoryFloor(bool quick) {
  const MemoryFloor mf = MeasureFloor(quick);
  return {{"suite", "all"},
          {"kind", "memory_floor"},
          {"bytes", mf.bytes},
          {"memcpy_gbps", mf.memcpy_gbps},
          {"read_gbps", mf.read_gbps},
          {"fill_gbps", mf.fill_gbps},
          {"dram_bytes", mf.dram_bytes},
          {"dram_memcpy_gbps", mf.dram_memcpy_gbps},
          {"dram_read_gbps", mf.dram_read_gbps},
          {"dram_fill_gbps", mf.dram_fill_gbps}};
}

void RunPeer(AllRun* run) {
  const int reps = run->opt.quick ? 20 : 200;
  std::fprintf(stderr, "[peer] FadeLink codec pipeline, %d reps per shape and ratio...\n", reps);
  for (json& j : TimeFadeLinkPipeline(reps)) run->records.push_back(std::move(j));
  const std::string script = PythonDir() + "/codec_peer.py";
  std::vector<std::string> argv = {run->opt.python,     script, "--threads", "1", "--reps",
                                   std::to_string(reps)};
  std::fprintf(stderr, "[peer] PyTorch (%s) on the same shapes, 1 thread...\n",
               run->opt.python.c_str());
  size_t got = 0;
  const agents::ChildRunResult cr = RunAllChild(
      *run, argv, run->opt.quick ? 40.0 : 600.0, (run->dir / "logs/peer.stderr.log").string(),
      [&](const std::string& line) {
        json j = json::parse(line, nullptr, false);
        if (!j.is_object()) return;
        if (!j.contains("suite")) j["suite"] = "peer";
        run->records.push_back(std::move(j));
        ++got;
      },
      nullptr);
  SuiteRun sr;
  sr.name = "peer";
  sr.seconds = cr.seconds;
  sr.records = got;
  bool skipped = false;
  for (const json& r : run->by_suite("peer")) {
    if (r.value("kind", "") == "skipped") {
      skipped = true;
      sr.detail = r.value("reason", "");
    }
  }
  if (cr.spawn_failed) {
    sr.status = "skipped";
    sr.detail = run->opt.python + " could not be started";
  } else if (skipped) {
    sr.status = "skipped";
  } else if (cr.timed_out) {
    sr.status = "timeout";
  } else {
    sr.status = cr.exit.exit_code == 0 ? "ok" : "failed";
    if (cr.exit.exit_code != 0)
      sr.detail = "exit code " + std::to_string(cr.exit.exit_code) + " (see logs/peer.stderr.log)";
  }
  run->suites.push_back(sr);
}

std::vector<AllJson> PeerComparison(const AllRun& run) {
  std::vector<json> out;
  const std::vector<json> peer = run.by_suite("peer");
  for (const json& f : peer) {
    if (f.value("kind", "") != "fadelink") continue;
    for (const json& t : peer) {
      if (t.value("kind", "") != "torch" || t.value("shape", "") != f.value("shape", "") ||
          std::abs(t.value("ratio", 0.0) - f.value("ratio", 0.0)) > 1e-6) {
        continue;
      }
      json c = {{"shape", f["shape"]}, {"ratio", f["ratio"]}, {"k", f["k"]}};
      for (const char* stage : {"encode_us", "decode_dense_us", "decode_sparse_us"}) {
        const double a = f.value(stage, 0.0), b = t.value(stage, 0.0);
        c[std::string("fadelink_") + stage] = a;
        c[std::string("torch_") + stage] = b;
        c[std::string("speedup_") + stage] = a > 0 ? b / a : 0.0;
      }
      // The codec suite's nearest figure (fadelead, C' = 16, fp16, same shape and ratio: the
      // density-refined ranking instead of plain top-k), for reference.
      for (const json& r : run.by_suite("codec")) {
        const std::string shape = r.value("shape", "");
        const bool same_shape = shape.find(std::to_string(f.value("h", 0)) + "x" +
                                           std::to_string(f.value("w", 0))) != std::string::npos ||
                                shape == f.value("shape", "");
        if (same_shape && r.value("policy", "") == "fadelead" && r.value("quant", "") == "fp16" &&
            r.value("coded_channels", 0) == 16 &&
            std::abs(r.value("ratio", 0.0) - f.value("ratio", 0.0)) < 1e-6 &&
            r.contains("encode_us")) {
          c["codec_suite_encode_us"] = r["encode_us"];
          if (r.contains("decode_dense_us"))
            c["codec_suite_decode_dense_us"] = r["decode_dense_us"];
          break;
        }
      }
      out.push_back(std::move(c));
    }
  }
  return out;
}

std::vector<AllJson> CodecVsFloor(const AllRun& run, const AllJson& floor) {
  std::vector<json> out;
  if (floor.is_null()) return out;
  for (const json& r : run.by_suite("codec")) {
    if (!r.contains("encode_us") || !r.contains("shape") || !r.contains("k")) continue;
    if (r.value("policy", "") == "none") continue;  // sends nothing: no throughput to speak of
    int c = 0, h = 0, w = 0;
    if (std::sscanf(r.value("shape", "").c_str(), "%dx%dx%d", &c, &h, &w) != 3) {
      // Shapes named like "opv2v" carry their dimensions elsewhere.
      c = r.value("c", r.value("channels", 0));
      h = r.value("h", r.value("height", 0));
      w = r.value("w", r.value("width", 0));
    }
    if (c <= 0 || h <= 0 || w <= 0) continue;
    const double k = r.value("k", 0.0), bytes = r.value("bytes", 0.0);
    const double cells = static_cast<double>(h) * w;
    // Encode reads the confidence and density planes, gathers k cells of C fp32 and writes the
    // message.
    const double enc_bytes = 2 * cells * 4 + k * c * 4 + bytes;
    // Dense decode writes the C x H x W map and the mask; sparse decode writes k cells.
    const double dense_bytes = static_cast<double>(c) * cells * 4 + cells * 4 + bytes;
    json o = {{"shape", r["shape"]},
              {"policy", r.value("policy", "")},
              {"ratio", r.value("ratio", 0.0)},
              {"quant", r.value("quant", "")},
              {"coded_channels", r.value("coded_channels", c)},
              {"bytes", bytes}};
    auto gbps = [](double b, double us) { return us > 0 ? b / (us * 1e-6) / 1e9 : 0.0; };
    const double enc = gbps(enc_bytes, r.value("encode_us", 0.0));
    o["encode_gbps"] = enc;
    o["encode_of_read_floor"] = enc / floor.value("read_gbps", 1.0);
    if (r.contains("decode_sparse_us")) {
      // Sparse decode reads the message and writes k cells of C' fp32 plus their indices.
      const double cp = r.value("coded_channels", c);
      const double d = gbps(bytes + k * cp * 4 + k * 4, r.value("decode_sparse_us", 0.0));
      o["decode_sparse_gbps"] = d;
      o["decode_sparse_of_memcpy_floor"] = d / floor.value("memcpy_gbps", 1.0);
    }
    if (r.contains("decode_dense_us")) {
      const double d = gbps(dense_bytes, r.value("decode_dense_us", 0.0));
      o["decode_dense_gbps"] = d;
      o["decode_dense_of_fill_floor"] = d / floor.value("fill_gbps", 1.0);
    }
    out.push_back(std::move(o));
  }
  return out;
}

}  // namespace fadelink::bench
