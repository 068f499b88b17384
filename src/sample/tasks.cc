#include "sample/tasks.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "common/paths.h"

namespace demian::sample {

namespace {

Result<int> StepLimit(const nlohmann::json& j, int fallback, const std::string& what) {
  if (!j.contains("step_limit")) return fallback;
  if (!j["step_limit"].is_number_integer() || j["step_limit"].get<int>() < 1 || j["step_limit"].get<int>() > 100000)
    return Status::InvalidArgument(what + ": step_limit must be an integer in [1, 100000]");
  return j["step_limit"].get<int>();
}

std::string StringField(const nlohmann::json& j, const char* key) {
  return j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
}

}  // namespace

int TaskSuite::FindAtomic(const std::string& name) const {
  for (size_t i = 0; i < atomic.size(); ++i)
    if (atomic[i].name == name || atomic[i].text == name) return static_cast<int>(i);
  return -1;
}

int TaskSuite::FindComposite(const std::string& name) const {
  for (size_t i = 0; i < composite.size(); ++i)
    if (composite[i].name == name || composite[i].text == name) return static_cast<int>(i);
  return -1;
}

nlohmann::json TaskSuite::PhasesJson() const {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& c : composite) {
    nlohmann::json phases = nlohmann::json::array();
    for (int p : c.phases) phases.push_back(atomic[p].text);
    j[c.text] = phases;
  }
  return j;
}

Result<TaskSuite> ParseTaskSuite(const nlohmann::json& j, const std::string& name) {
  if (!j.is_object()) return Status::Corrupt(name + ": a suite file is a JSON object");
  TaskSuite s;
  s.name = j.value("name", std::filesystem::path(name).stem().string());
  s.path = name;
  if (!j.contains("tasks") || !j["tasks"].is_array() || j["tasks"].empty())
    return Status::InvalidArgument(name + ": a task suite needs a non-empty \"tasks\" list");
  const nlohmann::json defaults = j;
  DEMIAN_ASSIGN_OR_RETURN(int step_limit, StepLimit(defaults, 400, name));
  if (j.contains("seeds")) s.seeds = j.value("seeds", 5);
  if (j.contains("episodes")) s.episodes = j.value("episodes", 20);
  std::set<std::string> names;
  for (const auto& t : j["tasks"]) {
    AtomicTask a;
    a.name = StringField(t, "name");
    a.text = StringField(t, "text");
    const std::string what = name + ": task '" + a.name + "'";
    if (a.name.empty() || a.text.empty()) return Status::InvalidArgument(name + ": every task needs \"name\" and \"text\"");
    if (!names.insert(a.name).second || !names.insert(a.text).second)
      return Status::InvalidArgument(what + ": the name or text appears twice");
    const std::string skill = StringField(t, "skill");
    if (skill == "pick_place") {
      a.goal.skill = Skill::kPickPlace;
      const std::string cube = StringField(t, "cube"), pad = StringField(t, "pad");
      if (cube != "red" && cube != "blue") return Status::InvalidArgument(what + ": cube must be red or blue");
      if (pad != "green" && pad != "yellow") return Status::InvalidArgument(what + ": pad must be green or yellow");
      a.goal.cube = cube == "blue" ? kBlue : kRed;
      a.goal.pad = pad == "yellow" ? kYellow : kGreen;
    } else if (skill == "open_drawer") {
      a.goal.skill = Skill::kOpenDrawer;
    } else if (skill == "close_drawer") {
      a.goal.skill = Skill::kCloseDrawer;
    } else if (skill == "press_button") {
      a.goal.skill = Skill::kPressButton;
    } else {
      return Status::InvalidArgument(what + ": skill '" + skill +
                                     "' is not pick_place, open_drawer, close_drawer or press_button");
    }
    DEMIAN_ASSIGN_OR_RETURN(a.step_limit, StepLimit(t, step_limit, what));
    s.atomic.push_back(std::move(a));
  }
  if (j.contains("composites")) {
    if (!j["composites"].is_array()) return Status::InvalidArgument(name + ": composites must be a list");
    for (const auto& t : j["composites"]) {
      CompositeTask c;
      c.name = StringField(t, "name");
      c.text = StringField(t, "text");
      const std::string what = name + ": composite '" + c.name + "'";
      if (c.name.empty() || c.text.empty())
        return Status::InvalidArgument(name + ": every composite needs \"name\" and \"text\"");
      if (!names.insert(c.name).second || !names.insert(c.text).second)
        return Status::InvalidArgument(what + ": the name or text appears twice");
      if (!t.contains("phases") || !t["phases"].is_array() || t["phases"].size() < 2)
        return Status::InvalidArgument(what + ": phases must list at least two task names");
      for (const auto& p : t["phases"]) {
        int k = p.is_string() ? s.FindAtomic(p.get<std::string>()) : -1;
        if (k < 0) return Status::InvalidArgument(what + ": phase " + p.dump() + " is not a task of the suite");
        c.phases.push_back(k);
      }
      DEMIAN_ASSIGN_OR_RETURN(c.step_limit, StepLimit(t, step_limit * static_cast<int>(c.phases.size()) * 3 / 4, what));
      s.composite.push_back(std::move(c));
    }
  }
  if (s.seeds < 1 || s.episodes < 1) return Status::InvalidArgument(name + ": seeds and episodes must be positive");
  return s;
}

Result<TaskSuite> LoadTaskSuite(const std::string& name_or_path) {
  std::string path = name_or_path;
  bool builtin = name_or_path.find('/') == std::string::npos && !name_or_path.ends_with(".json");
  if (builtin) path = (std::filesystem::path(DataDir()) / "suites" / (name_or_path + ".json")).string();
  std::ifstream in(path);
  if (!in) return Status::NotFound(path + ": cannot open task suite" + (builtin ? " (built-in: sample)" : ""));
  std::stringstream ss;
  ss << in.rdbuf();
  nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) return Status::Corrupt(path + ": not valid JSON");
  return ParseTaskSuite(j, path);
}

LayoutNeeds NeedsOf(const std::vector<const AtomicTask*>& tasks) {
  LayoutNeeds n;
  bool drawer_seen = false;
  for (const AtomicTask* t : tasks) {
    if (t->goal.skill == Skill::kPickPlace) {
      n.cube[t->goal.cube] = true;
      n.pad[t->goal.pad] = true;
    }
    const bool drawer = t->goal.skill == Skill::kOpenDrawer || t->goal.skill == Skill::kCloseDrawer;
    if (drawer && !drawer_seen) n.drawer_starts_open = t->goal.skill == Skill::kCloseDrawer;
    drawer_seen |= drawer;
  }
  return n;
}

bool Succeeded(const AtomicTask& task, const WorldState& w) {
  switch (task.goal.skill) {
    case Skill::kPickPlace: {
      const int c = task.goal.cube, p = task.goal.pad;
      if (!w.cube_present[c] || !w.pad_present[p] || w.holding[c]) return false;
      const Vec3& cube = w.cube[c];
      const Vec3& pad = w.pad[p];
      return std::abs(cube[0] - pad[0]) <= kPadHalf && std::abs(cube[1] - pad[1]) <= kPadHalf &&
             cube[2] <= kPadTop + kCubeHalf + 0.01 && cube[2] >= kPadTop + kCubeHalf - 0.005;
    }
    case Skill::kOpenDrawer: return w.drawer >= 0.8 * kDrawerTravel;
    case Skill::kCloseDrawer: return w.drawer <= 0.2 * kDrawerTravel;
    case Skill::kPressButton: return w.button_max_depth >= 0.008;
  }
  return false;
}

void TaskProgress::Update(const AtomicTask& task, const WorldState& w) {
  switch (task.goal.skill) {
    case Skill::kPickPlace: {
      const int c = task.goal.cube, p = task.goal.pad;
      if (!w.cube_present[c]) break;
      const Vec3& cube = w.cube[c];
      if (std::abs(w.eef[0] - cube[0]) <= 0.02 && std::abs(w.eef[1] - cube[1]) <= 0.02 && w.eef[2] <= 0.05 &&
          w.opening >= 0.5)
        reached = true;
      if (w.holding[c]) {
        grasped = true;
        if (cube[2] >= kCubeHalf + 0.03) lifted = true;
        if (w.pad_present[p] && std::abs(cube[0] - w.pad[p][0]) <= kPadHalf && std::abs(cube[1] - w.pad[p][1]) <= kPadHalf)
          over_goal = true;
      }
      break;
    }
    case Skill::kPressButton: button_depth_m = std::max(button_depth_m, w.button_max_depth); break;
    case Skill::kOpenDrawer:
    case Skill::kCloseDrawer: {
      const bool open = task.goal.skill == Skill::kOpenDrawer;
      if (drawer_m < 0) drawer_start_m = drawer_m = w.drawer;
      drawer_m = open ? std::max(drawer_m, w.drawer) : std::min(drawer_m, w.drawer);
      break;
    }
  }
  if (Succeeded(task, w)) done = true;
}

std::string TaskProgress::Stage(const AtomicTask& task) const {
  switch (task.goal.skill) {
    case Skill::kPickPlace:
      return done ? "placed" : over_goal ? "over_goal" : lifted ? "lifted" : grasped ? "grasped" : reached ? "reached" : "none";
    case Skill::kPressButton: return done ? "pressed" : button_depth_m >= 0.001 ? "touched" : "none";
    case Skill::kOpenDrawer:
    case Skill::kCloseDrawer:
      if (done) return "done";
      return drawer_m >= 0 && std::abs(drawer_m - drawer_start_m) >= 0.02 ? "moved" : "none";
  }
  return "none";
}

nlohmann::json TaskProgress::ToJson(const AtomicTask& task) const {
  nlohmann::json j = {{"stage", Stage(task)}};
  auto r1 = [](double v) { return std::round(v * 10) / 10; };
  if (task.goal.skill == Skill::kPressButton) j["button_depth_mm"] = r1(button_depth_m * 1000);
  if (task.goal.skill == Skill::kOpenDrawer || task.goal.skill == Skill::kCloseDrawer)
    j["drawer_cm"] = r1(std::max(0.0, drawer_m) * 100);
  return j;
}

}  // namespace demian::sample
