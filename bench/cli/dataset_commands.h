// `fadelink dataset ...`: data in and out of FadeLink (today: `dataset export`, the training
// data of the learned model, agents/include/fadelink/agents/dataset/training_export.h).
#pragma once

#include <CLI/CLI.hpp>

namespace fadelink::cli {

void AddDatasetCommands(CLI::App& app);

}  // namespace fadelink::cli
