#include "codec_commands.h"

#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli_options.h"
#include "fadelink/agents/tools/codec_files.h"
#include "fadelink/codec/codec.h"

namespace fadelink::cli {
namespace {

using namespace fadelink::agents;  // the codec file tools (tools/codec_files.h)

// Reports a failed Status the CLI11 way: message on stderr, non-zero exit.
template <typename T>
T Take(StatusOr<T> v) {
  if (!v.ok()) {
    std::fprintf(stderr, "fadelink: %s\n", v.status().ToString().c_str());
    throw CLI::RuntimeError(1);
  }
  return std::move(v).value();
}

void PrintHeader(const codec::MessageHeader& h, size_t bytes) {
  std::printf(
      "message     %zu bytes (header %zu, index %u, payload %u, body on wire %u%s, checksum %zu)\n",
      bytes, codec::kHeaderSize, h.index_bytes, h.payload_bytes, h.body_bytes,
      h.zstd ? " zstd" : "", codec::kChecksumSize);
  std::printf("version     %u\n", h.version);
  std::printf("sender      %u  frame %u  timestamp %lld ns\n", h.meta.sender, h.meta.sequence,
              static_cast<long long>(h.meta.stamp_ns));
  std::printf(
      "grid        %d x %d cells (W x H), x [%g, %g] y [%g, %g] m, voxel %g m, downsample %d\n",
      h.width, h.height, h.meta.grid.x_min, h.meta.grid.x_max, h.meta.grid.y_min, h.meta.grid.y_max,
      h.meta.grid.voxel_size, h.meta.grid.downsample);
  std::printf("channels    C %d  C' %d  %s\n", h.channels, h.compressed_channels,
              std::string(codec::QuantName(h.quant)).c_str());
  std::printf("selection   policy %s  k %lld  ratio %.4f%%  index coding %s\n",
              std::string(codec::PolicyName(h.policy)).c_str(), static_cast<long long>(h.k),
              100.0 * h.ratio(), std::string(codec::IndexCodingName(h.index_coding)).c_str());
  const auto& p = h.meta.pose;
  std::printf("pose        [%g %g %g %g; %g %g %g %g; %g %g %g %g]\n", p[0], p[1], p[2], p[3], p[4],
              p[5], p[6], p[7], p[8], p[9], p[10], p[11]);
}

void PrintEncode(const EncodeFileResult& r) {
  const codec::EncodeStats& stats = r.stats;
  const double dense_bytes = 4.0 * r.channels * r.height * r.width;
  std::printf("input       %d x %d x %d (%.0f bytes as fp32)\n", r.channels, r.height, r.width,
              dense_bytes);
  std::printf("sent        k %lld of %lld candidates, ratio %.4f%%%s, index coding %s\n",
              static_cast<long long>(stats.k), static_cast<long long>(stats.candidates),
              100.0 * stats.ratio, stats.budget_limited ? " (budget-limited)" : "",
              std::string(codec::IndexCodingName(stats.index_coding)).c_str());
  std::printf(
      "bytes       %zu total = %zu header + %zu index + %zu payload -> %zu body%s + %zu checksum\n",
      stats.total_bytes, codec::kHeaderSize, stats.index_bytes, stats.payload_bytes,
      stats.body_bytes, stats.zstd ? " (zstd)" : "", codec::kChecksumSize);
  std::printf("compression %.1fx against dense fp32\n",
              dense_bytes / static_cast<double>(r.message.size()));
  std::printf("error       max abs %.6g  rmse %.6g  relative %.6g (sent cells, C' -> C included)\n",
              r.max_abs_error, r.rmse, r.relative_error);
}

void PrintDecode(const DecodeFileOptions& a, const DecodeFileResult& r) {
  PrintHeader(r.header, r.bytes);
  if (r.sparse) {
    std::printf("sparse      %zu cells x %d channels%s\n", r.cells, r.channels,
                a.output.empty() ? "" : (" -> " + a.output).c_str());
    return;
  }
  std::printf("dense       %d x %d x %d%s\n", r.channels, r.height, r.width,
              a.output.empty() ? "" : (" -> " + a.output).c_str());
}

struct FitArgs {
  std::vector<std::string> inputs;
  int channels = 16;
  std::string output, prefix;
};

void PrintFit(const FitArgs& a, const FitFileResult& r) {
  std::printf("fit         %zu files, %lld cells, C %d -> C' %d\n", r.files,
              static_cast<long long>(r.samples), r.channels, r.out_channels);
  std::printf("explained   %.4f%% of the variance\n", 100.0 * r.explained);
  for (int i = 0; i < std::min(r.out_channels, 8); ++i)
    std::printf("  component %d: %.4f%%\n", i, 100.0 * r.component[i]);
  std::printf("wrote       %s (%sencoder.weight/bias, %sdecoder.weight/bias)\n", a.output.c_str(),
              a.prefix.c_str(), a.prefix.c_str());
}

}  // namespace

void AddCodecCommands(CLI::App& app) {
  auto encode_args = std::make_shared<EncodeFileOptions>();
  CLI::App* enc = app.add_subcommand("encode", "Encode a feature map into one FadeLink message");
  EncodeFileOptions& e = *encode_args;
  AddOption(enc, "features", e.features, "C x H x W features (.npy or .safetensors[:tensor])")
      ->required();
  AddOption(enc, "-o,--output", e.output, "Write the message here");
  AddOption(enc, "--confidence", e.confidence, "1 x H x W confidence map");
  AddOption(enc, "--density", e.density, "1 x H x W points per cell");
  AddOption(enc, "--receiver-confidence", e.receiver_confidence,
            "Receiver's confidence (where2comm request)");
  AddOption(enc, "--receiver-density", e.receiver_density, "Receiver's density (cosdh demand)");
  AddOption(enc, "--confidence-head", e.confidence_head,
            "Confidence generator weights when no map is given");
  AddOption(enc, "--policy", e.policy,
            "none, dense, topk, threshold, where2comm, cosdh, fadelead, cbp")
      ->capture_default_str();
  AddOption(enc, "--ratio", e.ratio, "Cap on the fraction of cells sent", 0.0f, 1.0f)
      ->capture_default_str();
  AddOption(enc, "--threshold", e.threshold, "Threshold mode: score > t");
  AddOption(enc, "--quant", e.quant, "fp32, fp16, bf16, int8")->capture_default_str();
  AddOption(enc, "--zstd", e.zstd, "zstd level, 0 = off", 0, 22)->capture_default_str();
  AddOption(enc, "--budget", e.budget, "Byte budget per message (rate control)");
  AddOption(enc, "--compressor", e.compressor, "Channel compressor weights (.safetensors)");
  AddOption(enc, "--compressor-prefix", e.compressor_prefix, "Tensor name prefix in that file");
  AddOption(enc, "--grid", e.grid, "opv2v, dair, v2xr or auto")->capture_default_str();
  AddOption(enc, "--sender", e.sender, "Sender id");
  AddOption(enc, "--frame", e.frame, "Frame sequence number");
  AddOption(enc, "--cbp-r", e.cbp_r, "CBP anchor ratio r", 0.0f, 1.0f)->capture_default_str();
  AddOption(enc, "--cbp-tau", e.cbp_tau, "CBP mined ratio tau", 0.0f, 1.0f)->capture_default_str();
  enc->add_flag("--cbp-budget-mode", e.cbp_budget_mode,
                "Spend leftover budget on mined background");
  enc->callback([encode_args] { PrintEncode(Take(EncodeFeatureFile(*encode_args))); });

  auto da = std::make_shared<DecodeFileOptions>();
  auto decode_mb = std::make_shared<size_t>(codec::kDefaultDecodeBudget >> 20);
  CLI::App* dec =
      app.add_subcommand("decode", "Decode a message to a dense .npy (or sparse cells)");
  AddOption(dec, "message", da->input, "Encoded message")->required();
  AddOption(dec, "-o,--output", da->output, "Dense C x H x W .npy (sparse: [k, C] .npy)");
  AddOption(dec, "--mask", da->mask, "1 x H x W mask .npy");
  AddOption(dec, "--compressor", da->compressor, "Decompressor weights for C' -> C");
  AddOption(dec, "--compressor-prefix", da->prefix, "Tensor name prefix in that file");
  AddOption(dec, "--max-decode-mb", *decode_mb, "Refuse a message whose decode needs more memory",
            size_t{1}, size_t{1} << 20)
      ->capture_default_str();
  dec->add_flag("--sparse", da->sparse, "Decode cells only, no dense map");
  dec->callback([da, decode_mb] {
    da->max_decode_bytes = *decode_mb << 20;
    PrintDecode(*da, Take(DecodeMessageFile(*da)));
  });

  auto inspect_input = std::make_shared<std::string>();
  CLI::App* ins = app.add_subcommand("inspect", "Print a message's header and check it");
  AddOption(ins, "message", *inspect_input, "Encoded message")->required();
  auto inspect_mb = std::make_shared<size_t>(codec::kDefaultDecodeBudget >> 20);
  AddOption(ins, "--max-decode-mb", *inspect_mb, "Refuse a message whose decode needs more memory",
            size_t{1}, size_t{1} << 20)
      ->capture_default_str();
  ins->callback([inspect_input, inspect_mb] {
    const InspectFileResult r = Take(InspectMessageFile(*inspect_input, *inspect_mb << 20));
    PrintHeader(r.header, r.bytes);
    std::printf("valid       %s\n", r.full_decode.ok()
                                        ? "yes (checksum, index and payload verified)"
                                        : r.full_decode.ToString().c_str());
    if (!r.full_decode.ok()) throw CLI::RuntimeError(1);
  });

  auto fa = std::make_shared<FitArgs>();
  CLI::App* fit =
      app.add_subcommand("fit", "Fit a PCA channel compressor C -> C' from sample feature files");
  AddOption(fit, "features", fa->inputs, "Sample C x H x W feature files")->required();
  AddOption(fit, "--channels", fa->channels, "C'", 1, 65535)->capture_default_str();
  AddOption(fit, "-o,--output", fa->output, "Output .safetensors")->required();
  AddOption(fit, "--prefix", fa->prefix, "Tensor name prefix");
  fit->callback([fa] {
    PrintFit(*fa, Take(FitPcaCompressor(fa->inputs, fa->channels, fa->output, fa->prefix)));
  });
}

}  // namespace fadelink::cli
