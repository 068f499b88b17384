// tasks.h — the task set of the sample world: what `demian sample` demonstrates and what
// `demian eval --suite sample` measures, from one definition (suites/sample.json).
//
// A task suite file is a report suite (results/suite.h reads "name", "kind", "all_tasks", ...) that
// also carries the tasks:
//
//   "step_limit": 400, "seeds": 5, "episodes": 20,             (evaluation defaults)
//   "tasks": [{"name": "pick_red_green", "text": "pick up the red cube and place it on the green pad",
//              "skill": "pick_place", "cube": "red", "pad": "green"},
//             {"name": "open_drawer", "text": "open the drawer", "skill": "open_drawer"}, ...],
//   "composites": [{"name": "drawer_then_button", "text": "open the drawer, then press the button",
//                   "phases": ["open_drawer", "press_button"], "step_limit": 600}, ...]
//
// skill is pick_place (with cube red|blue and pad green|yellow), open_drawer, close_drawer or
// press_button; a task may set its own "step_limit". Success predicates on the simulator state:
//   pick_place    the cube rests on the pad: released, centre within the pad's square, at most
//                 1 cm above resting height
//   open_drawer   drawer opening >= 80% of its travel (0.16 m)
//   close_drawer  drawer opening <= 20% of its travel (closed past 80% of the travel)
//   press_button  the cap has been pushed down >= 8 mm since the episode (layout) started
// A composite's phase k counts as reached when its k-th task's predicate holds after phases
// 1..k-1 were reached; the composite succeeds when every phase is reached.
//
// Thread-safety: values and pure functions.
// Errors: NotFound (no such suite file), Corrupt (bad JSON), InvalidArgument (an unknown skill,
// colour or phase name, duplicate names, an empty task list), each naming the file.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "sample/scene.h"
#include "sample/sim.h"

namespace demian::sample {

struct AtomicTask {
  std::string name;
  std::string text;  // the instruction, also the task string of the dataset and the results
  Goal goal;
  int step_limit = 400;
};

struct CompositeTask {
  std::string name;
  std::string text;
  std::vector<int> phases;  // indices into TaskSuite::atomic
  int step_limit = 600;
};

struct TaskSuite {
  std::string name;
  std::string path;  // where it was read from
  std::vector<AtomicTask> atomic;
  std::vector<CompositeTask> composite;
  int seeds = 5;
  int episodes = 20;

  // Index of the task named `name` (or whose text is `name`), -1 if none.
  int FindAtomic(const std::string& name) const;
  int FindComposite(const std::string& name) const;
  // {"composite text": ["phase 1 text", ...]}: the file `demian serve --phases` reads.
  nlohmann::json PhasesJson() const;
};

Result<TaskSuite> ParseTaskSuite(const nlohmann::json& j, const std::string& name);
// A built-in name ("sample" -> <DataDir()>/suites/sample.json) or a path to a suite file.
Result<TaskSuite> LoadTaskSuite(const std::string& name_or_path);

// What a layout must hold for these tasks (a composite: the union of its phases; the drawer
// starts open when the first drawer task closes it).
LayoutNeeds NeedsOf(const std::vector<const AtomicTask*>& tasks);

// The success predicate of `task` on the simulator state.
bool Succeeded(const AtomicTask& task, const WorldState& world);

// How far an episode got toward one atomic task: what `demian eval` writes beside a failure so
// that "0/20" says where the policy stops (docs/eval.md "progress"). Update() after every control
// step; the milestones only ever turn true.
//   pick_place   reached   the open gripper came within 2 cm (x, y) of the cube, below 5 cm
//                grasped   the cube was held
//                lifted    the held cube rose 3 cm above its resting height
//                over_goal the held cube's centre was over the pad's square
//                placed    the success predicate held
//   press_button the deepest press (button_depth_m); stage touched (>= 1 mm), pressed (>= 8 mm)
//   open/close_drawer the drawer's extreme opening (drawer_m); stage moved (2 cm toward the
//                goal), done (the success predicate held)
struct TaskProgress {
  bool reached = false, grasped = false, lifted = false, over_goal = false, done = false;
  double button_depth_m = 0;
  double drawer_m = -1;  // unset until the first Update
  double drawer_start_m = 0;

  void Update(const AtomicTask& task, const WorldState& world);
  // The last milestone reached ("none" before the first).
  std::string Stage(const AtomicTask& task) const;
  // {"stage": ..., and "button_depth_mm" or "drawer_cm" where the skill has one}.
  nlohmann::json ToJson(const AtomicTask& task) const;
};

}  // namespace demian::sample
