// molmobot_parse.h — the byte-level parsing behind the MolmoBot reader (molmobot.h), kept free
// of libhdf5 so a fuzz target can drive it (fuzz/molmobot_fuzz.cc).
//
// MolmoBot writes dicts as JSON text (Python json.dumps, sorted keys) stored in uint8 rows
// right-padded with NUL bytes; Python's json writes the non-standard tokens Infinity,
// -Infinity and NaN for non-finite floats (task_info's `position_error` holds Infinity on
// trajectories where the object was never reached). ParseLenientJson accepts exactly those three
// bare tokens (outside strings) and reads them as JSON null; everything else is strict JSON.
//
// Thread-safety: pure functions over their arguments.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "common/status.h"
#include "dataset/dataset.h"

namespace demian::dataset::molmobot {

// Largest JSON text accepted from one row or one obs_scene (bounds memory on corrupt files).
inline constexpr size_t kMaxJsonBytes = 16u << 20;

// `bytes` up to (not including) the first NUL.
std::string_view TrimNul(std::string_view bytes);

// Parses JSON, reading bare Infinity / -Infinity / NaN as null. kCorrupt with the parser's
// message (byte offset included) when the text is not JSON, is empty, or exceeds kMaxJsonBytes;
// the caller adds the file and HDF5 path.
Result<nlohmann::json> ParseLenientJson(std::string_view text);

// How one dict-valued action or qpos row flattens into a vector: its keys in sorted order (as
// json.dumps(sort_keys=True) writes them) with each value's width. A value is a number (width 1)
// or an array of numbers (nulls allowed: they read as NaN).
struct VectorLayout {
  std::vector<std::pair<std::string, int>> groups;
  int width() const;
  // "<prefix>.<key>.<i>" for every element, in order.
  std::vector<std::string> Names(const std::string& prefix) const;
};

// The layout of `row`. kCorrupt when it is not an object, is empty, or holds a value that is
// neither a number nor an array of numbers (nested arrays, strings, objects), or wider than 4096.
Result<VectorLayout> LayoutOf(const nlohmann::json& row);

// Writes row's values into out[0 .. layout.width()). kCorrupt when the row's keys or widths
// differ from `layout` (the message names the key).
Status Flatten(const nlohmann::json& row, const VectorLayout& layout, double* out);

// Adds row's keys that `layout` lacks (kept in key order). kCorrupt when row is not a layout
// (LayoutOf's errors) or gives a known key another width. Commands are dicts of move groups, and
// a planner step need not command every group (a TCP move commands the arm, a gripper action
// every actuator), so the action layout is the union over a trajectory's rows.
Status MergeLayout(const nlohmann::json& row, VectorLayout* layout);

// Like Flatten, but keys of `layout` the row lacks are left untouched and reported false in
// `present` (one flag per layout group); keys the layout lacks are ignored. kCorrupt when a
// present key has another width or non-numbers.
Status FlattenPresent(const nlohmann::json& row, const VectorLayout& layout, double* out, std::vector<bool>* present);

// What the reader takes from obs_scene (a JSON object; anything else gives an empty SceneInfo).
struct SceneInfo {
  std::string task;         // task_description, else text
  std::string task_type;    // task_type ("pick_and_place", ...)
  double policy_dt_ms = 0;  // 0 when absent or not a positive number
  // policy_phases, as phase id -> name. The authors' planner writes {name: id}; {id: name}
  // (string keys holding integers) is accepted too. Entries that are neither are skipped.
  std::map<int64_t, std::string> phases;
  // Objects the task names, human-readable: for each referral_expressions entry (pickup_obj,
  // place_receptacle, ...) its most probable expression; else object_name /
  // place_receptacle_name made readable (ReadableObjectName); plus the names in an `objects`
  // array (strings, or objects with name/category), if one is present. Distinct, in that order.
  std::vector<std::string> objects;
  std::string robot_type;  // robot_name / robot_type / robot when a string, else ""
};
SceneInfo ParseObsScene(const nlohmann::json& scene);

// "Apple_2_17" -> "apple": underscores and dashes become spaces, words that are numbers or long
// hex ids are dropped, lower case.
std::string ReadableObjectName(const std::string& name);

// Frames per second from policy_dt_ms: 1000 / dt, rounded to an integer when within 0.01 of one
// (66.667 ms -> 15). 0 when dt is not positive.
double FpsFromPolicyDt(double policy_dt_ms);

// The name of phase `id`: the obs_scene map's, else the MolmoBot planner's own numbering
// (0 unknown, 1 gripper-open, 2 pregrasp, 3 grasp, 4 gripper-close, 5 lift, 6 preplace,
// 7 place, 8 retreat, 9 go_home; -1, the sensor's "no phase", is unknown), else "phase <id>".
// Returned readable: '_' and '-' become spaces ("go_home" -> "go home").
std::string PhaseName(int64_t id, const std::map<int64_t, std::string>& phases);

// Runs of equal ids in ids[0 .. frames) as contiguous spans named by PhaseName. `frames` may be
// smaller than ids.size() (the reader drops the last state).
std::vector<LabelSpan> PhaseSpans(const std::vector<int64_t>& ids, int64_t frames,
                                  const std::map<int64_t, std::string>& phases);

}  // namespace demian::dataset::molmobot
