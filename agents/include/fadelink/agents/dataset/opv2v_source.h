// DatasetSource: an agent replays a recorded scenario (`--dataset opv2v:DIR[/SCENARIO]`) instead
// of sensing the simulated scene. Agent i is the scenario's i-th agent in OpenCOOD's order
// (opv2v.h: CAVs by folder name, roadside units last); every frame gives its recorded LiDAR pose
// (the pose it reports too), its points for the BevEncoder, and its targets by the chosen rule.
// A frame that cannot be read (a missing, malformed or truncated file) is reported by Load and
// skipped by the agent, which counts it.
#pragma once

#include <string>
#include <vector>

#include "fadelink/agents/dataset/opv2v.h"
#include "fadelink/agents/sim/lidar.h"
#include "fadelink/agents/sim/scene.h"
#include "fadelink/core/box.h"
#include "fadelink/core/status.h"

namespace fadelink::agents {

class DatasetSource {
 public:
  // `spec` is "opv2v:DIR" (opv2v.h's Opv2vScenario::Open reads DIR), `targets` "opencood" or
  // "recorded". kInvalidArgument for another format, rule or an agent id outside the scenario;
  // the scenario's errors otherwise.
  static StatusOr<DatasetSource> Open(const std::string& spec, const std::string& targets,
                                      int agent_id);

  const Opv2vScenario& scenario() const { return scenario_; }
  int frames() const { return scenario_.num_frames(); }
  // The agent's state before its first frame is read (pose of frame 0 when it reads, else
  // identity): the transport needs a pose and a kind at start.
  const AgentState& initial_state() const { return initial_; }

  // Frame `frame`'s state (id, kind, poses, sensor height), points and targets in its sensor
  // frame with their unseen flags. Errors name the file; the outputs are then unspecified.
  Status Load(int frame, AgentState* state, PointCloud* cloud, std::vector<core::Box3d>* targets,
              std::vector<uint8_t>* unseen);

 private:
  DatasetSource(Opv2vScenario scenario, Opv2vTargetOptions targets, int agent_id)
      : scenario_(std::move(scenario)), targets_(targets), agent_id_(agent_id) {}
  Opv2vScenario scenario_;
  Opv2vTargetOptions targets_;
  int agent_id_ = 0;
  AgentState initial_;
  Opv2vAgentFrame frame_;
};

}  // namespace fadelink::agents
