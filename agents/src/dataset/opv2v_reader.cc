// The OPV2V reader (opv2v.h): frame yamls, the scenario's folders, and the targets as OpenCOOD's
// loader builds them.
#include <Eigen/LU>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "fadelink/agents/dataset/opv2v.h"
#include "fadelink/agents/dataset/pcd.h"

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;

constexpr double kRad = M_PI / 180.0;
constexpr double kCavLidarHeight = 1.9;  // OPV2V's roof LiDAR above the ground (m)

Status FieldError(const std::string& name, int line, const std::string& field,
                  const std::string& what, StatusCode code = StatusCode::kParseError) {
  return Status(code, name + ":" + std::to_string(line) + ": " + field + ": " + what);
}

bool ToDouble(const YamlNode& n, double* v) {
  if (!n.is_scalar()) return false;
  const std::string& s = n.scalar();
  if (s == ".nan" || s == ".NaN" || s == ".NAN") {
    *v = NAN;
    return true;
  }
  if (s == ".inf" || s == ".Inf" || s == "+.inf" || s == "-.inf" || s == "-.Inf") {
    *v = s[0] == '-' ? -INFINITY : INFINITY;
    return true;
  }
  const char* b = s.data() + (!s.empty() && s[0] == '+' ? 1 : 0);
  const auto r = std::from_chars(b, s.data() + s.size(), *v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

Status Number(const YamlNode& n, const std::string& name, const std::string& field, double* v) {
  if (!ToDouble(n, v)) return FieldError(name, n.line(), field, "not a number");
  if (!std::isfinite(*v))
    return FieldError(name, n.line(), field, "not finite", StatusCode::kOutOfRange);
  return OkStatus();
}

template <size_t N>
Status Numbers(const YamlNode* n, int parent_line, const std::string& name,
               const std::string& field, std::array<double, N>* out) {
  if (n == nullptr) return FieldError(name, parent_line, field, "missing");
  if (!n->is_sequence() || n->items().size() != N)
    return FieldError(name, n->line(), field, "not a list of " + std::to_string(N) + " numbers");
  for (size_t i = 0; i < N; ++i)
    FADELINK_RETURN_IF_ERROR(
        Number(n->items()[i], name, field + "[" + std::to_string(i) + "]", &(*out)[i]));
  return OkStatus();
}

bool ToInt(const std::string& s, int64_t* v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}

// Sorted names of the files in `dir` ending in `ext`, without it.
std::vector<std::string> Stems(const fs::path& dir, const std::string& ext) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.size() > ext.size() && n.compare(n.size() - ext.size(), ext.size(), ext) == 0 &&
        n.find("additional") == std::string::npos && !e.is_directory())
      out.push_back(n.substr(0, n.size() - ext.size()));
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<std::string> Subfolders(const fs::path& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_directory()) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

bool IsScenario(const fs::path& dir) {
  for (const std::string& s : Subfolders(dir)) {
    int64_t id = 0;
    if (ToInt(s, &id)) return true;
  }
  return false;
}

}  // namespace

// OpenCOOD's x_to_world (roll, yaw, pitch in degrees).
Eigen::Matrix4d Opv2vPoseMatrix(const std::array<double, 6>& p) {
  const double r = p[3] * kRad, y = p[4] * kRad, q = p[5] * kRad;
  const double cy = std::cos(y), sy = std::sin(y), cr = std::cos(r), sr = std::sin(r),
               cp = std::cos(q), sp = std::sin(q);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m(0, 3) = p[0];
  m(1, 3) = p[1];
  m(2, 3) = p[2];
  m(0, 0) = cp * cy;
  m(0, 1) = cy * sp * sr - sy * cr;
  m(0, 2) = -cy * sp * cr - sy * sr;
  m(1, 0) = sy * cp;
  m(1, 1) = sy * sp * sr + cy * cr;
  m(1, 2) = -sy * sp * cr + cy * sr;
  m(2, 0) = sp;
  m(2, 1) = -cp * sr;
  m(2, 2) = cp * cr;
  return m;
}

Status ParseOpv2vFrame(const YamlNode& root, const std::string& name, Opv2vFrameYaml* out) {
  *out = Opv2vFrameYaml();
  if (!root.is_map())
    return FieldError(name, std::max(1, root.line()), "document", "not a mapping");
  FADELINK_RETURN_IF_ERROR(
      Numbers(root.Find("lidar_pose"), 1, name, "lidar_pose", &out->lidar_pose));
  FADELINK_RETURN_IF_ERROR(
      Numbers(root.Find("true_ego_pos"), 1, name, "true_ego_pos", &out->true_ego_pos));
  // predicted_ego_pos and ego_speed: OpenCOOD reads them only for some models; V2V4Real's files
  // lack them, so they default to the true pose and 0.
  out->predicted_ego_pos = out->true_ego_pos;
  if (root.Find("predicted_ego_pos"))
    FADELINK_RETURN_IF_ERROR(Numbers(root.Find("predicted_ego_pos"), 1, name, "predicted_ego_pos",
                                     &out->predicted_ego_pos));
  if (const YamlNode* s = root.Find("ego_speed"))
    FADELINK_RETURN_IF_ERROR(Number(*s, name, "ego_speed", &out->ego_speed));
  const YamlNode* vehicles = root.Find("vehicles");
  if (vehicles == nullptr) return FieldError(name, 1, "vehicles", "missing");
  if (!vehicles->is_map() && vehicles->kind() != YamlNode::Kind::kNull)
    return FieldError(name, vehicles->line(), "vehicles", "not a mapping of vehicle ids");
  for (const auto& [key, v] : vehicles->entries()) {
    Opv2vVehicle veh;
    const std::string field = "vehicles." + key;
    if (!ToInt(key, &veh.id)) return FieldError(name, v.line(), field, "the id is not an integer");
    if (!v.is_map()) return FieldError(name, v.line(), field, "not a mapping");
    FADELINK_RETURN_IF_ERROR(
        Numbers(v.Find("location"), v.line(), name, field + ".location", &veh.location));
    FADELINK_RETURN_IF_ERROR(
        Numbers(v.Find("center"), v.line(), name, field + ".center", &veh.center));
    FADELINK_RETURN_IF_ERROR(
        Numbers(v.Find("angle"), v.line(), name, field + ".angle", &veh.angle));
    FADELINK_RETURN_IF_ERROR(
        Numbers(v.Find("extent"), v.line(), name, field + ".extent", &veh.extent));
    for (double e : veh.extent)
      if (e <= 0) return FieldError(name, v.line(), field + ".extent", "a half size <= 0");
    if (const YamlNode* s = v.Find("speed"))
      FADELINK_RETURN_IF_ERROR(Number(*s, name, field + ".speed", &veh.speed));
    out->vehicles.push_back(veh);
  }
  if (const YamlNode* t = root.Find("fadelink_targets")) {
    if (!t->is_sequence()) return FieldError(name, t->line(), "fadelink_targets", "not a list");
    out->has_targets = true;
    for (const YamlNode& id : t->items()) {
      int64_t v = 0;
      if (!id.is_scalar() || !ToInt(id.scalar(), &v))
        return FieldError(name, id.line(), "fadelink_targets", "not an integer id");
      out->targets.push_back(v);
    }
  }
  return OkStatus();
}

Status ReadOpv2vFrame(const std::string& path, Opv2vFrameYaml* out) {
  FADELINK_ASSIGN_OR_RETURN(const YamlNode root, ReadYamlFile(path));
  return ParseOpv2vFrame(root, path, out);
}

StatusOr<Opv2vTargets> ParseOpv2vTargets(const std::string& name) {
  if (name == "opencood") return Opv2vTargets::kOpenCood;
  if (name == "recorded") return Opv2vTargets::kRecorded;
  return Status(StatusCode::kInvalidArgument,
                "'" + name + "' is not a target rule (opencood or recorded)");
}

StatusOr<Opv2vScenario> Opv2vScenario::Open(const std::string& dir) {
  fs::path path(dir);
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return Status(StatusCode::kNotFound, "no folder '" + dir + "'");
  if (!IsScenario(path)) {
    // A split (or dataset) folder: its first scenario.
    fs::path found;
    for (const std::string& s : Subfolders(path))
      if (IsScenario(path / s)) {
        found = path / s;
        break;
      }
    if (found.empty())
      return Status(StatusCode::kNotFound,
                    "'" + dir + "' holds no scenario (a folder of CAV id folders)");
    path = found;
  }
  Opv2vScenario s;
  s.dir_ = path.string();
  std::vector<Opv2vAgent> rsus;
  for (const std::string& name : Subfolders(path)) {
    int64_t id = 0;
    if (!ToInt(name, &id))
      return Status(StatusCode::kParseError,
                    "scenario '" + s.dir_ + "': folder '" + name + "' is not a CAV id");
    Opv2vAgent a{name, id < 0, (path / name).string()};
    (a.rsu ? rsus : s.agents_).push_back(a);
  }
  // OpenCOOD moves the roadside unit behind the CAVs (it is never the ego).
  s.agents_.insert(s.agents_.end(), rsus.begin(), rsus.end());
  s.frames_ = Stems(s.agents_[0].dir, ".yaml");
  if (s.frames_.empty())
    return Status(StatusCode::kNotFound,
                  "scenario '" + s.dir_ + "': '" + s.agents_[0].dir + "' has no frame (.yaml)");
  const std::set<std::string> ego(s.frames_.begin(), s.frames_.end());
  for (const Opv2vAgent& a : s.agents_) {
    const std::vector<std::string> frames = Stems(a.dir, ".yaml");
    for (const std::string& f : frames)
      if (!ego.count(f))
        return Status(StatusCode::kCorrupt, "'" + a.dir + "' has frame " + f + " that the ego '" +
                                                s.agents_[0].dir + "' lacks");
    if (frames.size() != s.frames_.size()) {
      const std::set<std::string> have(frames.begin(), frames.end());
      for (const std::string& f : s.frames_)
        if (!have.count(f))
          return Status(StatusCode::kCorrupt, "'" + a.dir + "' lacks frame " + f + " of the ego");
    }
  }
  return s;
}

Status Opv2vScenario::Load(int agent, int frame, const Opv2vTargetOptions& options,
                           Opv2vAgentFrame* out) const {
  if (agent < 0 || agent >= num_agents() || frame < 0 || frame >= num_frames())
    return Status(StatusCode::kOutOfRange, "agent " + std::to_string(agent) + " frame " +
                                               std::to_string(frame) + " outside the scenario");
  const std::string& name = frames_[frame];
  std::vector<Opv2vFrameYaml> yaml(agents_.size());
  std::vector<bool> have(agents_.size(), false);
  // The ego's yaml and points must read; a neighbour whose yaml does not only adds no targets.
  FADELINK_RETURN_IF_ERROR(ReadOpv2vFrame(agents_[agent].dir + "/" + name + ".yaml", &yaml[agent]));
  have[agent] = true;
  for (int a = 0; a < num_agents(); ++a)
    if (a != agent) have[a] = ReadOpv2vFrame(agents_[a].dir + "/" + name + ".yaml", &yaml[a]).ok();
  PcdPoints points;
  FADELINK_RETURN_IF_ERROR(ReadPcdFile(agents_[agent].dir + "/" + name + ".pcd", &points));
  out->cloud.Clear();
  out->cloud.points.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i)
    out->cloud.points.push_back({points.xyz[3 * i], points.xyz[3 * i + 1], points.xyz[3 * i + 2]});
  out->dropped_points = points.dropped;

  const Opv2vFrameYaml& ego = yaml[agent];
  out->world_from_sensor = Opv2vPoseMatrix(ego.lidar_pose);
  const double height = ego.lidar_pose[2] - ego.true_ego_pos[2];
  out->sensor_height = height >= 0.3 ? height : kCavLidarHeight;
  const Eigen::Matrix4d sensor_from_world = out->world_from_sensor.inverse();
  const double z_shift = agents_[agent].rsu ? out->sensor_height - kCavLidarHeight : 0.0;

  std::set<int64_t> own, wanted(ego.targets.begin(), ego.targets.end());
  for (const Opv2vVehicle& v : ego.vehicles) own.insert(v.id);
  std::set<int64_t> taken;
  out->targets.clear();
  out->target_ids.clear();
  out->unseen.clear();
  // The ego first, then the others in agent order: the first listing of an id wins.
  std::vector<int> order = {agent};
  for (int a = 0; a < num_agents(); ++a)
    if (a != agent) order.push_back(a);
  for (int a : order) {
    if (!have[a]) continue;
    const Opv2vFrameYaml& y = yaml[a];
    if (options.rule == Opv2vTargets::kOpenCood &&
        std::hypot(y.lidar_pose[0] - ego.lidar_pose[0], y.lidar_pose[1] - ego.lidar_pose[1]) >
            options.com_range)
      continue;
    for (const Opv2vVehicle& v : y.vehicles) {
      if (taken.count(v.id)) continue;
      if (options.rule == Opv2vTargets::kRecorded && !wanted.count(v.id)) continue;
      const std::array<double, 6> pose = {v.location[0] + v.center[0],
                                          v.location[1] + v.center[1],
                                          v.location[2] + v.center[2],
                                          v.angle[0],
                                          v.angle[1],
                                          v.angle[2]};
      const Eigen::Matrix4d t = sensor_from_world * Opv2vPoseMatrix(pose);
      if (options.rule == Opv2vTargets::kOpenCood) {
        bool inside = true;
        for (int c = 0; c < 8 && inside; ++c) {
          const Eigen::Vector4d corner((c & 1 ? 1 : -1) * v.extent[0],
                                       (c & 2 ? 1 : -1) * v.extent[1],
                                       (c & 4 ? 1 : -1) * v.extent[2], 1.0);
          const Eigen::Vector4d p = t * corner;
          const double z = p.z() + z_shift;
          inside = p.x() >= options.range[0] && p.x() <= options.range[3] &&
                   p.y() >= options.range[1] && p.y() <= options.range[4] &&
                   z >= options.range[2] && z <= options.range[5];
        }
        if (!inside) continue;
      }
      taken.insert(v.id);
      core::Box3d b;
      b.x = static_cast<float>(t(0, 3));
      b.y = static_cast<float>(t(1, 3));
      b.z = static_cast<float>(t(2, 3));
      b.l = static_cast<float>(2 * v.extent[0]);
      b.w = static_cast<float>(2 * v.extent[1]);
      b.h = static_cast<float>(2 * v.extent[2]);
      b.yaw = static_cast<float>(std::atan2(t(1, 0), t(0, 0)));
      out->targets.push_back(b);
      out->target_ids.push_back(v.id);
      out->unseen.push_back(own.count(v.id) ? 0 : 1);
    }
  }
  return OkStatus();
}

}  // namespace fadelink::agents
