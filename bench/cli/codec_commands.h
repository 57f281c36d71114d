// The codec's file tools as `fadelink` subcommands: encode, decode, inspect, fit. Parsing and
// printing only; the work is agents/tools/codec_files.h.
#pragma once

#include <CLI/CLI.hpp>

namespace fadelink::cli {

void AddCodecCommands(CLI::App& app);

}  // namespace fadelink::cli
