#include "fadelink/agents/dataset/opv2v_source.h"

namespace fadelink::agents {

StatusOr<DatasetSource> DatasetSource::Open(const std::string& spec, const std::string& targets,
                                            int agent_id) {
  const size_t colon = spec.find(':');
  if (colon == std::string::npos || spec.substr(0, colon) != "opv2v")
    return Status(StatusCode::kInvalidArgument,
                  "--dataset '" + spec + "': expected opv2v:DIR[/SCENARIO]");
  Opv2vTargetOptions options;
  FADELINK_ASSIGN_OR_RETURN(options.rule, ParseOpv2vTargets(targets));
  FADELINK_ASSIGN_OR_RETURN(Opv2vScenario scenario, Opv2vScenario::Open(spec.substr(colon + 1)));
  if (agent_id < 0 || agent_id >= scenario.num_agents())
    return Status(StatusCode::kInvalidArgument,
                  "id " + std::to_string(agent_id) + " outside the scenario's agents 0.." +
                      std::to_string(scenario.num_agents() - 1) + " (" + scenario.dir() + ")");
  DatasetSource source(std::move(scenario), options, agent_id);
  const Opv2vAgent& me = source.scenario_.agents()[agent_id];
  source.initial_.id = agent_id;
  source.initial_.kind = me.rsu ? AgentKind::kRoadsideUnit : AgentKind::kVehicle;
  source.initial_.vehicle_id = me.rsu ? -1 : static_cast<int>(std::stoll(me.cav_id));
  Opv2vFrameYaml first;
  if (ReadOpv2vFrame(me.dir + "/" + source.scenario_.frames()[0] + ".yaml", &first).ok()) {
    source.initial_.world_from_sensor = Opv2vPoseMatrix(first.lidar_pose);
    source.initial_.reported_pose = source.initial_.world_from_sensor;
  }
  return source;
}

Status DatasetSource::Load(int frame, AgentState* state, PointCloud* cloud,
                           std::vector<core::Box3d>* targets, std::vector<uint8_t>* unseen) {
  FADELINK_RETURN_IF_ERROR(scenario_.Load(agent_id_, frame, targets_, &frame_));
  *state = initial_;
  state->world_from_sensor = frame_.world_from_sensor;
  state->reported_pose = frame_.world_from_sensor;
  state->sensor_height = frame_.sensor_height;
  std::swap(*cloud, frame_.cloud);
  *targets = frame_.targets;
  *unseen = frame_.unseen;
  return OkStatus();
}

}  // namespace fadelink::agents
