// Shared by the multi-process agent tests (demo, faults, share modes): a small demo run and
// the files it writes.
#pragma once

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "fadelink/agents/launcher/demo.h"

namespace fadelink::agents::testing {

// An empty per-process directory under the system temp dir.
inline std::string FreshTempDir(const std::string& name) {
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fadelink_" + name + "_" + std::to_string(getpid())))
                              .string();
  std::filesystem::remove_all(dir);
  return dir;
}

// Two connected vehicles and the roadside unit on a 30-vehicle scene, writing into `dir`.
inline DemoConfig SmallDemo(const std::string& dir, int frames) {
  DemoConfig d;
  d.binary = FADELINK_AGENT_RUNNER;
  d.live_table = false;
  d.startup_s = 2.5;
  d.agent.scene.seed = 3;
  d.agent.scene.num_vehicles = 30;
  d.agent.scene.num_connected = 2;
  d.agent.scene.roadside_unit = true;
  d.agent.frames = frames;
  // Generous: the tests must pass on a loaded machine, where agents fall behind real time and
  // an 80 ms deadline leaves nothing to fuse.
  d.agent.deadline_ms = 300;
  d.agent.output_dir = dir;
  return d;
}

inline nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
}

}  // namespace fadelink::agents::testing
