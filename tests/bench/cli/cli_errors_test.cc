// The real `fadelink` binary on bad input (issue 19): every numeric option of every subcommand
// (read from each --help) refuses malformed and out-of-range text with one line naming the
// option and the range; files that are directories, missing or crafted give one line and exit 1;
// no input aborts (exit 134); a command that fails leaves no output file behind.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "fadelink/core/file_io.h"
#include "fadelink/core/npy.h"
#include "test_util.h"

namespace {

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;

struct Run {
  int exit_code = -1;
  std::string out, err;
};

std::string Quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Runs fadelink with `args` through sh (`prefix` goes before it, e.g. a ulimit).
Run Fadelink(const std::vector<std::string>& args, const std::string& prefix = "") {
  static const fs::path dir =
      fs::temp_directory_path() / ("fadelink_cli_io_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::string cmd = prefix + "exec " + Quote(FADELINK_CLI);
  for (const std::string& a : args) cmd += " " + Quote(a);
  cmd += " >" + Quote((dir / "out").string()) + " 2>" + Quote((dir / "err").string());
  const int status = std::system(cmd.c_str());
  Run r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = Slurp(dir / "out");
  r.err = Slurp(dir / "err");
  return r;
}

// A failure as the issue asks for it: not 0, not an abort, one line on stderr.
void CheckOneLineFailure(const Run& r) {
  CAPTURE(r.exit_code, r.err);
  CHECK(r.exit_code != 0);
  CHECK(r.exit_code != 134);
  CHECK(r.exit_code < 128);  // no signal
  CHECK_THAT(r.err, StartsWith("fadelink: "));
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
}

struct NumericOption {
  std::vector<std::string> command;  // {"bench", "codec"}
  std::string name, type;            // "--iters", "INT"
};

// The numeric options --help lists for `command` and, recursively, its subcommands.
void Collect(const std::vector<std::string>& command, std::vector<NumericOption>* out) {
  std::vector<std::string> args = command;
  args.push_back("--help");
  const Run help = Fadelink(args);
  REQUIRE(help.exit_code == 0);
  std::istringstream lines(help.out);
  const std::regex option(R"(^\s+(?:-\w,)?(--[\w-]+) (INT|UINT|FLOAT)\b)");
  const std::regex sub(R"(^  ([a-z][\w-]*)\s{2,}\S)");
  bool subcommands = false;
  for (std::string line; std::getline(lines, line);) {
    std::smatch m;
    if (line.rfind("Subcommands:", 0) == 0) subcommands = true;
    if (!subcommands && std::regex_search(line, m, option))
      out->push_back({command, m[1].str(), m[2].str()});
    if (subcommands && std::regex_search(line, m, sub)) {
      std::vector<std::string> next = command;
      next.push_back(m[1].str());
      Collect(next, out);
    }
  }
}

TEST_CASE("every numeric option refuses bad numbers with one line naming it and its range",
          "[cli]") {
  std::vector<NumericOption> options;
  Collect({}, &options);
  // The commands the issue names are all there.
  auto has = [&](const std::string& cmd, const std::string& name) {
    return std::any_of(options.begin(), options.end(), [&](const NumericOption& o) {
      return !o.command.empty() && o.command.back() == cmd && o.name == name;
    });
  };
  REQUIRE(has("encode", "--budget"));
  REQUIRE(has("decode", "--max-decode-mb"));
  REQUIRE(has("fit", "--channels"));
  REQUIRE(has("agent", "--vehicles"));
  REQUIRE(has("codec", "--iters"));
  REQUIRE(options.size() > 60);
  for (const NumericOption& o : options) {
    // Bad for every type: trailing junk, empty, hex, beyond double; integers: 2^64 and beyond,
    // an exponent; floats: NaN and infinities; unsigned: a sign.
    std::vector<std::string> bad = {"12x", "", "0x10", "1e999"};
    if (o.type == "FLOAT") bad.insert(bad.end(), {"nan", "inf", "-inf"});
    if (o.type != "FLOAT") bad.insert(bad.end(), {"18446744073709551616", "1e3"});
    if (o.type == "UINT") bad.insert(bad.end(), {"-5", "-0"});
    if (o.type == "INT") bad.push_back("-99999999999999999999999");
    for (const std::string& value : bad) {
      // --name=value: CLI11 would read "-inf" after a space as a short option; an empty value
      // after "=" counts as missing, so it goes as a separate argument.
      std::vector<std::string> args = o.command;
      if (value.empty())
        args.insert(args.end(), {o.name, value});
      else
        args.push_back(o.name + "=" + value);
      CAPTURE(args);
      const Run r = Fadelink(args);
      CheckOneLineFailure(r);
      CHECK_THAT(r.err, Contains(o.name + ": '" + value + "' is not ") && Contains(" in ["));
    }
  }
}

TEST_CASE("named ranges: the message gives the option's own bounds", "[cli]") {
  const Run budget = Fadelink({"encode", "x.npy", "--budget", "-5"});
  CheckOneLineFailure(budget);
  CHECK(budget.err == "fadelink: --budget: '-5' is not an integer in [0, 18446744073709551615]\n");
  const Run ratio = Fadelink({"encode", "x.npy", "--ratio", "1.5"});
  CHECK(ratio.err == "fadelink: --ratio: '1.5' is not a number in [0, 1]\n");
  const Run zstd = Fadelink({"encode", "x.npy", "--zstd", "23"});
  CHECK(zstd.err == "fadelink: --zstd: '23' is not an integer in [0, 22]\n");
  const Run mb = Fadelink({"decode", "m.flnk", "--max-decode-mb", "0"});
  CHECK(mb.err == "fadelink: --max-decode-mb: '0' is not an integer in [1, 1048576]\n");
  // In range still parses: the command then fails on its missing file, not on the number.
  const Run ok = Fadelink({"encode", "/nonexistent/x.npy", "--budget", "4000", "--ratio", "1e-2"});
  CheckOneLineFailure(ok);
  CHECK_THAT(ok.err, Contains("/nonexistent/x.npy"));
}

TEST_CASE("directories, missing and unreadable files give one line, never an abort", "[cli]") {
  const fs::path dir =
      fs::temp_directory_path() / ("fadelink_cli_files_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string fifo = (dir / "fifo").string();
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  const std::string missing = (dir / "missing.flnk").string();
  struct Case {
    std::vector<std::string> args;
    std::string says;
  };
  const std::vector<Case> cases = {
      {{"decode", dir.string()}, "is not a regular file"},
      {{"inspect", dir.string()}, "is not a regular file"},
      {{"decode", missing}, "No such file or directory"},
      {{"inspect", missing}, "No such file or directory"},
      {{"decode", fifo}, "is not a regular file"},
      {{"inspect", fifo}, "is not a regular file"},
      {{"encode", dir.string() + "/f.npy"}, "No such file or directory"},
      {{"fit", dir.string() + "/f.npy", "-o", (dir / "c.safetensors").string()},
       "No such file or directory"},
  };
  for (const Case& c : cases) {
    CAPTURE(c.args);
    const Run r = Fadelink(c.args);
    CheckOneLineFailure(r);
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.err, Contains(c.says));
  }
  fs::remove_all(dir);
}

// Entries of `dir` (a failed command must add none: no output, no .partial).
std::vector<std::string> Listing(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST_CASE("a failing command leaves no output file; a small message cannot cost gigabytes",
          "[cli]") {
  using fadelink::codec::testing::AmplifiedMessage;
  const fs::path dir =
      fs::temp_directory_path() / ("fadelink_cli_out_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "in");
  fs::create_directories(dir / "out");
  const fs::path out = dir / "out";
  // A real message of a 16 x 32 x 32 map (64 KB decoded), made by the CLI itself.
  const auto maps = fadelink::codec::testing::MakeMaps(16, 32, 32, 5);
  const std::string features = (dir / "in" / "f.npy").string();
  REQUIRE(fadelink::core::WriteNpy(features, maps.features).ok());
  const std::string message = (dir / "in" / "m.flnk").string();
  REQUIRE(Fadelink({"encode", features, "-o", message, "--policy", "dense", "--ratio", "1"})
              .exit_code == 0);

  // The mask's folder is missing: neither file is written.
  Run r =
      Fadelink({"decode", message, "-o", (out / "ok.npy").string(), "--mask", "/missing/m.npy"});
  CheckOneLineFailure(r);
  CHECK_THAT(r.err, Contains("/missing/m.npy"));
  CHECK(Listing(out).empty());
  // A disk that fills half-way (a 4 KB file size limit; SIGXFSZ ignored so the write fails):
  // no truncated .npy, message or report is left.
  const std::string limit = "trap '' XFSZ; ulimit -f 8; ";
  r = Fadelink({"decode", message, "-o", (out / "ok.npy").string()}, limit);
  CheckOneLineFailure(r);
  CHECK_THAT(r.err, Contains("ok.npy") && Contains("File too large"));
  r = Fadelink({"decode", message, "--sparse", "-o", (out / "cells.npy").string()}, limit);
  CheckOneLineFailure(r);
  r = Fadelink({"encode", features, "-o", (out / "m.flnk").string(), "--policy", "dense", "--ratio",
                "1", "--quant", "fp32"},
               limit);
  CheckOneLineFailure(r);
  CHECK_THAT(r.err, Contains("m.flnk"));
  r = Fadelink(
      {"fit", features, features, "--channels", "4", "-o", (out / "pca.safetensors").string()},
      "trap '' XFSZ; ulimit -f 0; ");
  CheckOneLineFailure(r);
  CHECK(Listing(out).empty());
  // Without the limit the same decode writes both files, whole.
  r = Fadelink(
      {"decode", message, "-o", (out / "ok.npy").string(), "--mask", (out / "mask.npy").string()});
  CHECK(r.exit_code == 0);
  CHECK(Listing(out) == std::vector<std::string>{"mask.npy", "ok.npy"});
  auto decoded = fadelink::core::ReadNpyTensor((out / "ok.npy").string());
  REQUIRE(decoded.ok());
  CHECK(decoded->shape() == maps.features.shape());

  // 31 KB claiming 1000 x 1000 cells of 256 fp32 channels: refused by the decoder's budget
  // (it used to decode at 3 GB peak RSS).
  const std::string amplified = (dir / "in" / "amplified.flnk").string();
  REQUIRE(fadelink::core::WriteFileAtomic(amplified, AmplifiedMessage(1000, 1000, 256)).ok());
  r = Fadelink({"decode", amplified, "-o", (out / "big.npy").string()});
  CheckOneLineFailure(r);
  CHECK_THAT(r.err, Contains("resource_exhausted") && Contains("needs 3080000000 bytes"));
  CHECK(Listing(out) == std::vector<std::string>{"mask.npy", "ok.npy"});
  r = Fadelink({"inspect", amplified});
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.out, Contains("valid       resource_exhausted"));
  fs::remove_all(dir);
}

}  // namespace
