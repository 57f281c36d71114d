// `bench all`'s results: results.jsonl, one CSV per suite, and report.md with a section per
// question (bytes per method, the bandwidth relation, AP against bytes, latency and capacity, the
// codec against the memory floor, the PyTorch peer) and a generic table for the other suites.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "all_bench.h"
#include "fadelink/core/file_io.h"

namespace fadelink::bench {

namespace fs = std::filesystem;
using json = AllJson;
using PlotMap = std::map<std::string, AllJson>;

std::string UtcStamp(const char* format) {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, format, &tm);
  return buf;
}

std::string Num(double v, const char* format) {
  char buf[48];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string ReadText(const fs::path& path) {
  std::ifstream f(path);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

namespace {

std::string CsvCell(const json& v) {
  std::string s;
  if (v.is_string()) {
    s = v.get<std::string>();
  } else if (v.is_null()) {
    return "";
  } else {
    s = v.dump();
  }
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

// Keys in order of first appearance over the records.
std::vector<std::string> Columns(const std::vector<json>& records, bool scalars_only) {
  std::vector<std::string> cols;
  std::set<std::string> seen;
  for (const json& r : records) {
    for (auto it = r.begin(); it != r.end(); ++it) {
      if (scalars_only && (it.value().is_array() || it.value().is_object())) continue;
      if (seen.insert(it.key()).second) cols.push_back(it.key());
    }
  }
  return cols;
}

Status WriteCsv(const fs::path& path, const std::vector<json>& records) {
  std::ostringstream f;
  const std::vector<std::string> cols = Columns(records, false);
  for (size_t i = 0; i < cols.size(); ++i) f << (i ? "," : "") << CsvCell(cols[i]);
  f << "\n";
  for (const json& r : records) {
    for (size_t i = 0; i < cols.size(); ++i) {
      f << (i ? "," : "");
      if (r.contains(cols[i])) f << CsvCell(r[cols[i]]);
    }
    f << "\n";
  }
  return core::WriteFileAtomic(path.string(), f.str());
}

std::string Fmt(const json& v) {
  if (v.is_number_float()) {
    const double d = v.get<double>();
    char buf[48];
    if (d != 0 && (std::abs(d) >= 1e7 || std::abs(d) < 1e-3)) {
      std::snprintf(buf, sizeof buf, "%.3g", d);
    } else if (std::abs(d) >= 100) {
      std::snprintf(buf, sizeof buf, "%.0f", d);
    } else {
      std::snprintf(buf, sizeof buf, "%.3g", d);
    }
    return buf;
  }
  if (v.is_string()) {
    std::string s = v.get<std::string>();
    std::replace(s.begin(), s.end(), '|', '/');
    return s;
  }
  if (v.is_null()) return "";
  return v.dump();
}

// Nested objects one level deep become "outer.inner" fields (the transport suite nests its
// latency summaries); arrays are dropped.
json Flatten(const json& r) {
  json out = json::object();
  for (auto it = r.begin(); it != r.end(); ++it) {
    if (it.value().is_object()) {
      for (auto in = it.value().begin(); in != it.value().end(); ++in) {
        if (!in.value().is_structured()) out[it.key() + "." + in.key()] = in.value();
      }
    } else if (!it.value().is_array()) {
      out[it.key()] = it.value();
    }
  }
  return out;
}

// A generic Markdown table of the records' scalar fields (at most max_rows rows, max_cols columns).
std::string MarkdownTable(const std::vector<json>& raw, size_t max_rows, size_t max_cols,
                          const std::set<std::string>& drop = {"suite"}) {
  std::vector<json> records;
  for (const json& r : raw) records.push_back(Flatten(r));
  std::vector<std::string> cols;
  for (const std::string& c : Columns(records, true)) {
    if (!drop.count(c) && cols.size() < max_cols) cols.push_back(c);
  }
  if (cols.empty()) return "";
  std::ostringstream md;
  md << "|";
  for (const auto& c : cols) md << " " << c << " |";
  md << "\n|";
  for (size_t i = 0; i < cols.size(); ++i) md << "---|";
  md << "\n";
  for (size_t i = 0; i < records.size() && i < max_rows; ++i) {
    md << "|";
    for (const auto& c : cols)
      md << " " << (records[i].contains(c) ? Fmt(records[i][c]) : "") << " |";
    md << "\n";
  }
  if (records.size() > max_rows)
    md << "\n(" << records.size() - max_rows << " more rows in the CSV)\n";
  return md.str();
}

json WithoutArrays(json r) {
  for (auto it = r.begin(); it != r.end();)
    it = it.value().is_array() ? r.erase(it) : std::next(it);
  return r;
}

std::string CpuModel() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) return line.substr(colon + 2);
    }
  }
  return "unknown CPU";
}

std::string SuiteTable(const AllRun& run) {
  std::ostringstream md;
  md << "| suite | status | time (s) | records | quick options | detail "
        "|\n|---|---|---|---|---|---|\n";
  for (const SuiteRun& s : run.suites) {
    md << "| " << s.name << " | " << s.status << " | " << Num(s.seconds) << " | " << s.records
       << " | " << s.quick_args << " | " << s.detail << " |\n";
  }
  return md.str();
}

void ReportHeader(std::ostringstream& md, const AllRun& run, double total_s) {
  md << "# FadeLink benchmark report\n\n";
  md << "- Run: " << UtcStamp("%Y-%m-%d %H:%M:%S UTC") << ", mode **"
     << (run.opt.quick ? "quick" : "full") << "**, " << Num(total_s) << " s in all\n";
  md << "- Machine: " << CpuModel() << ", " << std::thread::hardware_concurrency()
     << " hardware threads\n";
  md << "- Files: `results.jsonl` (every record), one CSV per suite, PNG plots, `logs/` (each "
        "suite's stderr)\n";
  md << "- Regenerate: `fadelink bench all" << (run.opt.quick ? " --quick" : "")
     << " --out DIR`\n\n";
  std::string failed;
  for (const SuiteRun& s : run.suites) {
    if (SuiteFailed(s))
      failed += (failed.empty() ? "" : "; ") + s.name + " " + s.status +
                (s.detail.empty() ? "" : " (" + s.detail + ")");
  }
  md << "- Verdict: " << (failed.empty() ? "every suite passed" : "**FAILED**: " + failed)
     << "\n\n";
  for (const std::string& n : run.notes) md << "> " << n << "\n\n";
  md << "## Suites\n\n" << SuiteTable(run) << "\n";
}

void MethodsSection(std::ostringstream& md, const AllRun& run, const PlotMap& plots) {
  md << "## Bytes per frame per method\n\n";
  std::vector<json> methods;
  std::string on_air_source;
  for (const json& r : run.by_suite("bandwidth")) {
    const std::string kind = r.value("kind", "");
    if (kind == "method") methods.push_back(r);
    if (kind == "limit") on_air_source = r.value("on_air_source", "");
  }
  if (methods.empty()) {
    md << "_The bandwidth suite gave no figures (see the suites table)._\n\n";
  } else {
    Plot(md, plots, "bandwidth", "no plot");
    md << "Measured from real messages on the simulated scene (codec messages, packed points, "
          "packed "
          "boxes); on-air bytes from "
       << on_air_source
       << ". The 28 Mbit/s line is 350,000 bytes per "
          "100 ms frame.\n\n";
    md << "| dataset | shape | method | ratio | payload bytes | on-air bytes | radio frames | what "
          "is sent |\n"
          "|---|---|---|---|---|---|---|---|\n";
    for (const json& m : methods) {
      md << "| " << m.value("dataset_name", "") << " | " << m.value("shape", "") << " | "
         << m.value("method", "") << " | "
         << (m.value("ratio", 0.0) > 0 ? Num(m.value("ratio", 0.0) * 100, "%.0f%%") : "-") << " | "
         << Num(m.value("payload_bytes", 0.0), "%.0f") << " | "
         << Num(m.value("on_air_bytes", 0.0), "%.0f") << " | "
         << Num(m.value("radio_frames", 0.0), "%.0f") << " | " << Fmt(m.value("what", ""))
         << " |\n";
    }
    md << "\n";
  }
}

// One row per link, one column per dataset and ratio.
void RelationTable(std::ostringstream& md, const std::vector<json>& relations) {
  std::vector<std::string> keys, links;
  std::map<std::string, std::map<std::string, json>> cell;
  for (const json& r : relations) {
    const std::string key =
        r.value("dataset", "") + " " + Num(r.value("ratio", 0.0) * 100, "%.0f%%");
    const std::string link = r.value("link", "");
    if (std::find(keys.begin(), keys.end(), key) == keys.end()) keys.push_back(key);
    if (std::find(links.begin(), links.end(), link) == links.end()) links.push_back(link);
    cell[link][key] = r;
  }
  md << "| link |";
  for (const auto& k : keys) md << " " << k << " |";
  md << "\n|---|";
  for (size_t i = 0; i < keys.size(); ++i) md << "---|";
  md << "\n";
  for (const auto& l : links) {
    md << "| " << l << " |";
    for (const auto& k : keys) {
      const json& r = cell[l][k];
      const std::string v = r.value("verdict", "");
      md << " "
         << (v == "holds" || v == "holds exactly" ? "holds"
             : v == "holds approximately" ? "~ (x" + Num(r.value("factor", 0.0), "%.4f") + ")"
             : v == "fails" ? "**fails** (x" + Num(r.value("factor", 0.0), "%.2f") + ")"
                            : v)
         << " |";
    }
    md << "\n";
  }
}

void RelationFailures(std::ostringstream& md, const std::vector<json>& relations) {
  md << "\nWhere it does not hold, and why:\n\n";
  std::map<std::string, std::vector<std::string>> fails;
  std::map<std::string, std::string> explain;
  for (const json& r : relations) {
    if (r.value("verdict", "") != "fails") continue;
    fails[r.value("link", "")].push_back(r.value("dataset", "") + " " +
                                         Num(r.value("ratio", 0.0) * 100, "%.0f%%") + ": " +
                                         r.value("why", ""));
    explain[r.value("link", "")] = r.value("explain", "");
  }
  if (fails.empty()) md << "- It holds everywhere.\n";
  for (const auto& [link, where] : fails) {
    md << "- **" << link << "**: " << explain[link] << ". ";
    for (size_t i = 0; i < where.size(); ++i) md << (i ? "; " : "") << where[i];
    md << ".\n";
  }
  md << "\n";
}

void RelationSection(std::ostringstream& md, const AllRun& run) {
  md << "## Bandwidth relation\n\n";
  std::vector<json> relations;
  for (const json& r : run.by_suite("bandwidth")) {
    if (r.value("kind", "") == "relation") relations.push_back(r);
  }
  md << "The paper's relation V2VNet = V2XViT = AttFuse > When2Com > Early > 28 Mbit/s > "
        "Where2Comm = CORE > "
        "CoSDH = FadeLead > Late, checked on on-air bytes per dataset shape and ratio (\"=\" holds "
        "approximately when within x1.25).\n\n";
  if (relations.empty()) {
    md << "_No relation records (the bandwidth suite did not run)._\n\n";
  } else {
    RelationTable(md, relations);
    RelationFailures(md, relations);
  }
}

void DetectionSection(std::ostringstream& md, const AllRun& run, const PlotMap& plots) {
  md << "## AP against bytes per frame\n\n";
  Plot(md, plots, "ap_vs_bytes", "the detection suite gave no records");
  const std::vector<json> det = run.by_suite("detection");
  if (!det.empty()) md << MarkdownTable(det, 60, 12, {"suite", "_suite_run"}) << "\n";
}

void TransportSection(std::ostringstream& md, const AllRun& run, const PlotMap& plots) {
  md << "## Latency distributions\n\n";
  Plot(md, plots, "latency_cdf", "the transport suite gave no latency records");
  md << "## Capacity: agents at 10 Hz within 28 Mbit/s\n\n";
  std::vector<json> capacity, transport_other;
  for (const json& r : run.by_suite("transport")) {
    const std::string tag =
        r.value("test", "") + r.value("kind", "") + r.value("bench", "") + r.value("what", "");
    if (tag.find("capacity") != std::string::npos) {
      capacity.push_back(r);
    } else {
      transport_other.push_back(r);
    }
  }
  Plot(md, plots, "capacity", "no capacity records from the transport suite");
  if (!capacity.empty()) md << MarkdownTable(capacity, 40, 12, {"suite", "_suite_run"}) << "\n";
  std::vector<json> latency;
  for (const json& r : transport_other) {
    if (r.value("test", "") == "latency") latency.push_back(r);
  }
  if (!latency.empty()) {
    // One row per message kind: p50 / p99 of each path the record summarises.
    md << "| kind | bytes | path | n | p50 ms | p95 ms | p99 ms |\n|---|---|---|---|---|---|---|\n";
    for (const json& r : latency) {
      for (auto it = r.begin(); it != r.end(); ++it) {
        if (!it.value().is_object() || !it.value().contains("p50_ms")) continue;
        const json& l = it.value();
        md << "| " << Fmt(r.value("kind", json())) << " "
           << Fmt(r.value("fadelink_publish", json())) << " | " << Fmt(r.value("bytes", json()))
           << " | " << it.key() << " | " << Fmt(l.value("n", json())) << " | "
           << Fmt(l.value("p50_ms", json())) << " | " << Fmt(l.value("p95_ms", json())) << " | "
           << Fmt(l.value("p99_ms", json())) << " |\n";
      }
      if (r.contains("p50_ratio")) {
        md << "| " << Fmt(r.value("kind", json())) << " "
           << Fmt(r.value("fadelink_publish", json())) << " | | FadeLink / bare DDS p50 | | "
           << Fmt(r["p50_ratio"]) << " | | |\n";
      }
    }
    md << "\n";
  }
  std::vector<json> transport_rest;
  for (const json& r : transport_other) {
    if (r.value("test", "") != "latency") transport_rest.push_back(r);
  }
  if (!transport_rest.empty()) {
    std::vector<json> slim;
    for (const json& r : transport_rest) slim.push_back(WithoutArrays(r));
    md << "Transport figures:\n\n" << MarkdownTable(slim, 40, 14, {"suite", "_suite_run"}) << "\n";
  }
}

void CodecFloorSection(std::ostringstream& md, const AllRun& run, const PlotMap& plots,
                       const json& floor) {
  md << "## Codec throughput against the memory-bandwidth floor\n\n";
  if (!floor.is_null()) {
    md << "Measured in this run on one core, best of many repeats. The floor: buffers of the dense "
          "OPV2V map's size ("
       << Num(floor.value("bytes", 0.0) / 1e6, "%.2f")
       << " MB), reused as the codec reuses its own: memcpy "
       << Num(floor.value("memcpy_gbps", 0.0), "%.1f") << " GB/s, streaming read "
       << Num(floor.value("read_gbps", 0.0), "%.1f") << " GB/s, zero fill "
       << Num(floor.value("fill_gbps", 0.0), "%.1f") << " GB/s. DRAM ("
       << floor.value("dram_bytes", 0) / (1 << 20) << " MiB buffers): memcpy "
       << Num(floor.value("dram_memcpy_gbps", 0.0), "%.1f") << ", read "
       << Num(floor.value("dram_read_gbps", 0.0), "%.1f") << ", fill "
       << Num(floor.value("dram_fill_gbps", 0.0), "%.1f") << " GB/s.\n\n";
  }
  Plot(md, plots, "codec_floor", "the codec suite gave no timing records");
  const std::vector<json> vs_floor = CodecVsFloor(run, floor);
  if (!vs_floor.empty()) {
    md << "Encode counts the confidence and density planes read, the k x C fp32 values gathered "
          "and the "
          "message written; dense decode counts the C x H x W map and mask written plus the "
          "message read. "
          "`*_of_*_floor` is the fraction of the floor reached (1.0 = memory bound).\n\n";
    std::vector<json> sel;
    for (const json& r : vs_floor) {
      if (r.value("quant", "") == "fp16") sel.push_back(r);
    }
    md << MarkdownTable(sel.empty() ? vs_floor : sel, 60, 12) << "\n";
  }
}

void PeerSection(std::ostringstream& md, const AllRun& run) {
  md << "## PyTorch peer of the codec pipeline\n\n";
  const std::vector<json> cmp = PeerComparison(run);
  std::string peer_note;
  for (const json& r : run.by_suite("peer")) {
    if (r.value("kind", "") == "skipped") peer_note = r.value("reason", "");
    if (r.value("kind", "") == "torch_info") {
      md << "PyTorch " << r.value("torch", "") << " (" << r.value("python", "") << "), "
         << r.value("threads", 0) << " thread(s); FadeLink 1 thread.\n\n";
    }
  }
  if (cmp.empty()) {
    md << "_No comparison: "
       << (peer_note.empty() ? "the peer did not run (see the suites table)" : peer_note)
       << "._\n\n";
  } else {
    md << "The same pipeline on both sides: top-k cells by a given confidence, gather, 1x1 "
          "compression "
          "256 -> 16, fp16; decode: fp32, 1x1 back to 256, scatter onto the zeroed dense map "
          "(sparse: no "
          "scatter). FadeLink also writes and checks its wire format (index coding, header, XXH3), "
          "which "
          "the PyTorch side does not. Medians in microseconds; speed-up = PyTorch / FadeLink.\n\n";
    md << "| shape | ratio | k | encode FadeLink | encode PyTorch | speed-up | dense decode "
          "FadeLink | dense "
          "decode PyTorch | speed-up | sparse decode FadeLink | sparse decode PyTorch | speed-up "
          "|\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const json& c : cmp) {
      md << "| " << c.value("shape", "") << " | " << Num(c.value("ratio", 0.0) * 100, "%.0f%%")
         << " | " << c.value("k", 0);
      for (const char* s : {"encode_us", "decode_dense_us", "decode_sparse_us"}) {
        md << " | " << Num(c.value(std::string("fadelink_") + s, 0.0)) << " | "
           << Num(c.value(std::string("torch_") + s, 0.0)) << " | "
           << Num(c.value(std::string("speedup_") + s, 0.0), "%.2fx");
      }
      md << " |\n";
    }
    md << "\n";
  }
}

void OtherSuitesSection(std::ostringstream& md, const AllRun& run) {
  md << "## Other suites\n\n";
  for (const SuiteRun& s : run.suites) {
    if (s.name == "bandwidth" || s.name == "detection" || s.name == "transport" || s.name == "peer")
      continue;
    std::vector<json> recs = run.by_suite(s.name);
    if (recs.empty()) continue;
    for (json& r : recs) r = WithoutArrays(std::move(r));
    md << "### " << s.name << "\n\n"
       << MarkdownTable(recs, 40, 14, {"suite", "_suite_run"}) << "\n";
  }
}

}  // namespace

Status WriteResults(const AllRun& run) {
  std::string jsonl;
  for (const json& r : run.records) jsonl += r.dump() + "\n";
  FADELINK_RETURN_IF_ERROR(core::WriteFileAtomic((run.dir / "results.jsonl").string(), jsonl));
  std::map<std::string, std::vector<json>> per_suite;
  for (const json& r : run.records) per_suite[r.value("suite", "unknown")].push_back(r);
  for (const auto& [suite, recs] : per_suite) {
    std::string safe = suite;
    for (char& c : safe) {
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
    }
    FADELINK_RETURN_IF_ERROR(WriteCsv(run.dir / (safe + ".csv"), recs));
  }
  return OkStatus();
}

Status WriteReport(const AllRun& run, const AllJson& floor, double total_s) {
  const PlotMap plots = PlotIndex(run.dir);
  std::ostringstream md;
  ReportHeader(md, run, total_s);
  MethodsSection(md, run, plots);
  RelationSection(md, run);
  DetectionSection(md, run, plots);
  TransportSection(md, run, plots);
  CodecFloorSection(md, run, plots, floor);
  PeerSection(md, run);
  OtherSuitesSection(md, run);
  return core::WriteFileAtomic((run.dir / "report.md").string(), md.str());
}

}  // namespace fadelink::bench
