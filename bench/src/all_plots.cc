// `bench all`'s plots: bench/python/plot_report.py reads results.jsonl and writes the PNG files
// and plots.json, which the report links.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "all_bench.h"

namespace fadelink::bench {

namespace fs = std::filesystem;
using json = AllJson;

std::string PythonDir() {
  if (const char* env = std::getenv("FADELINK_BENCH_PYTHON_DIR")) return env;
  std::error_code ec;
  if (fs::exists(FADELINK_BENCH_PYTHON_INSTALL_DIR "/plot_report.py", ec))
    return FADELINK_BENCH_PYTHON_INSTALL_DIR;
  return FADELINK_BENCH_PYTHON_SOURCE_DIR;
}

void RunPlots(AllRun* run) {
  const std::string script = PythonDir() + "/plot_report.py";
  std::fprintf(stderr, "[plots] %s\n", script.c_str());
  std::string out_text;
  const agents::ChildRunResult cr = RunAllChild(
      *run,
      {run->opt.python, script, "--results", (run->dir / "results.jsonl").string(), "--out",
       run->dir.string()},
      run->opt.quick ? 40.0 : 300.0, (run->dir / "logs/plots.stderr.log").string(),
      [&](const std::string& l) { out_text += l + "\n"; }, nullptr);
  if (cr.spawn_failed || cr.exit.exit_code != 0) {
    run->notes.push_back(
        "Plots were not drawn: " + run->opt.python + " " + script +
        (cr.timed_out ? " timed out" : " failed (exit " + std::to_string(cr.exit.exit_code) + ")") +
        "; see logs/plots.stderr.log. The tables below carry the same figures.");
  }
}

std::map<std::string, AllJson> PlotIndex(const fs::path& dir) {
  std::map<std::string, AllJson> out;
  std::ifstream f(dir / "plots.json");
  if (!f) return out;
  const json j = json::parse(f, nullptr, false);
  if (!j.is_object() || !j.contains("plots")) return out;
  for (const json& p : j["plots"]) out[p.value("id", "")] = p;
  return out;
}

void Plot(std::ostringstream& md, const std::map<std::string, AllJson>& plots,
          const std::string& id, const std::string& missing) {
  auto it = plots.find(id);
  if (it != plots.end() && it->second.value("file", "") != "") {
    md << "![" << it->second.value("title", id) << "](" << it->second.value("file", "") << ")\n\n";
    if (it->second.contains("note")) md << it->second.value("note", "") << "\n\n";
  } else if (it != plots.end()) {
    md << "_Plot omitted: " << it->second.value("note", missing) << "_\n\n";
  } else {
    md << "_Plot omitted: " << missing << "_\n\n";
  }
}

}  // namespace fadelink::bench
