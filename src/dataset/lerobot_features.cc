#include "dataset/lerobot_features.h"

#include <algorithm>
#include <filesystem>
#include <map>
#include <optional>

#include "common/log.h"

namespace demian::dataset {

namespace fs = std::filesystem;

namespace {

constexpr int64_t kMaxDim = 1 << 16;

bool NumericDtype(const std::string& d) {
  for (const char* prefix : {"float", "int", "uint", "double"})
    if (d.rfind(prefix, 0) == 0) return true;
  return false;
}

bool Bookkeeping(const std::string& key) {
  for (const char* k : {"timestamp", "frame_index", "episode_index", "index", "task_index"})
    if (key == k) return true;
  return key.rfind("next.", 0) == 0;
}

// The length of a one-dimensional numeric feature, or nullopt when it is not one.
std::optional<int64_t> VectorDim(const nlohmann::json& f) {
  if (!f.is_object() || !f.contains("dtype") || !f["dtype"].is_string()) return std::nullopt;
  if (!NumericDtype(f["dtype"].get<std::string>())) return std::nullopt;
  if (!f.contains("shape") || !f["shape"].is_array() || f["shape"].empty()) return std::nullopt;
  int64_t n = 1, big = 0;
  for (const auto& d : f["shape"]) {
    if (!d.is_number_integer()) return std::nullopt;
    int64_t v = d.get<int64_t>();
    if (v < 1 || v > kMaxDim) return std::nullopt;
    if (v > 1 && ++big > 1) return std::nullopt;  // a matrix or an image, not a vector
    n *= v;
  }
  return n;
}

std::string Describe(const std::string& key, const nlohmann::json& f) {
  std::string dtype = f.is_object() && f.contains("dtype") && f["dtype"].is_string() ? f["dtype"].get<std::string>()
                                                                                     : "?";
  std::string shape;
  if (f.is_object() && f.contains("shape") && f["shape"].is_array() && dtype != "video" && dtype != "image") {
    for (const auto& d : f["shape"]) shape += (shape.empty() ? "" : ",") + d.dump();
    shape = "[" + shape + "]";
  }
  return key + " " + dtype + shape;
}

bool Contains(const std::string& s, const char* part) { return s.find(part) != std::string::npos; }

// Rank of `key` as a state candidate (lower is better), or -1 when it is none.
int StateRank(const std::string& key, int64_t dim) {
  if (key == "observation.state") return 0;
  if (key == "state") return 1;
  if (dim < 2) return -1;
  for (const char* k : {"observation.joint_state", "observation.joint_states", "observation.joints",
                        "observation.joint_positions", "observation.qpos", "observation.proprio",
                        "observation.proprioception", "observation.robot_state", "observation.states"})
    if (key == k) return 2;
  for (const char* k : {"observation.eef_pos", "observation.ee_pos", "observation.eef_pose", "observation.ee_pose",
                        "observation.cartesian_position", "observation.tcp_pose"})
    if (key == k) return 3;
  if (Contains(key, "action")) return -1;
  if (Contains(key, "state")) return 4;
  if (key.rfind("observation.", 0) == 0) return 5;
  return -1;
}

int ActionRank(const std::string& key, int64_t dim) {
  if (key == "action") return 0;
  if (key == "actions") return 1;
  if (dim < 2) return -1;
  if (key.rfind("action", 0) == 0) return 2;
  if (Contains(key, "action")) return 3;
  return -1;
}

struct Candidate {
  int rank;
  std::string key;
  int64_t dim;
  bool operator<(const Candidate& o) const { return rank != o.rank ? rank < o.rank : key < o.key; }
};

}  // namespace

Result<VectorKeys> ChooseVectorKeys(const nlohmann::json& features, const std::string& state_key,
                                    const std::string& action_key, const std::string& info_path) {
  VectorKeys out;
  if (!features.is_object()) return Status::Corrupt(info_path + ": `features` must be an object");
  std::map<std::string, int64_t> usable;  // key -> dim
  std::vector<Candidate> states, actions;
  for (const auto& [key, f] : features.items()) {
    out.seen.push_back(Describe(key, f));
    if (Bookkeeping(key)) continue;
    auto dim = VectorDim(f);
    // LeRobot's own names are read whatever their declared shape says (the data decides the
    // length; ParseInfo refuses an implausible shape), unless the dtype says they are no numbers.
    if (!dim && (key == "observation.state" || key == "action") && f.is_object() &&
        (!f.contains("dtype") || (f["dtype"].is_string() && NumericDtype(f["dtype"].get<std::string>()))))
      dim = 0;
    if (!dim) continue;
    usable[key] = *dim;
    if (int r = StateRank(key, *dim); r >= 0) states.push_back({r, key, *dim});
    if (int r = ActionRank(key, *dim); r >= 0) actions.push_back({r, key, *dim});
  }
  auto usable_list = [&] {
    std::string s;
    for (const auto& [k, d] : usable) s += (s.empty() ? "" : ", ") + k + " [" + std::to_string(d) + "]";
    return s.empty() ? std::string("none") : s;
  };
  auto pick = [&](const std::string& wanted, const char* flag, std::vector<Candidate>& candidates,
                  const std::string& other, std::string& key, int64_t& dim) -> Status {
    if (!wanted.empty()) {
      auto it = usable.find(wanted);
      if (it == usable.end())
        return Status::InvalidArgument(info_path + ": " + flag + " " + wanted +
                                       (features.contains(wanted) ? " is not a numeric vector feature"
                                                                  : " is not a feature") +
                                       "; numeric vector features: " + usable_list());
      key = it->first;
      dim = it->second;
      return Status::Ok();
    }
    std::sort(candidates.begin(), candidates.end());
    for (const auto& c : candidates) {
      if (c.key == other) continue;
      key = c.key;
      dim = c.dim;
      break;
    }
    return Status::Ok();
  };
  // An explicit key on one side is settled first, so detection on the other avoids it.
  if (!action_key.empty() || state_key.empty()) {
    DEMIAN_RETURN_IF_ERROR(pick(action_key, "--action-key", actions, state_key, out.action_key, out.action_dim));
    DEMIAN_RETURN_IF_ERROR(pick(state_key, "--state-key", states, out.action_key, out.state_key, out.state_dim));
  } else {
    DEMIAN_RETURN_IF_ERROR(pick(state_key, "--state-key", states, "", out.state_key, out.state_dim));
    DEMIAN_RETURN_IF_ERROR(pick(action_key, "--action-key", actions, out.state_key, out.action_key, out.action_dim));
  }
  if (!out.state_key.empty() && out.state_key == out.action_key)
    return Status::InvalidArgument(info_path + ": the state and the action cannot both be " + out.state_key);
  return out;
}

void LogVectorKeys(const std::string& info_path, const VectorKeys& keys) {
  auto seen = [&] {
    std::string s;
    for (const auto& f : keys.seen) s += (s.empty() ? "" : ", ") + f;
    return s.empty() ? std::string("none") : s;
  };
  auto dims = [](int64_t d) { return d > 0 ? " (" + std::to_string(d) + " values)" : std::string(); };
  if (keys.state_key.empty() && keys.action_key.empty()) {
    spdlog::warn("{}: no usable state or action vector (a numeric one-dimensional feature) among the features: {}; "
                 "motion and arm-pose captions and the gripper segmenter need one (--state-key / --action-key)",
                 info_path, seen());
    return;
  }
  if (keys.state_key.empty())
    spdlog::warn("{}: no usable state vector among the features: {} (--state-key KEY chooses one)", info_path, seen());
  if (keys.action_key.empty())
    spdlog::info("{}: no action vector among the features (--action-key KEY chooses one)", info_path);
  if ((!keys.state_key.empty() && keys.state_key != "observation.state") ||
      (!keys.action_key.empty() && keys.action_key != "action"))
    spdlog::info("{}: state read from `{}`{}, action from `{}`{}", info_path,
                 keys.state_key.empty() ? "-" : keys.state_key, dims(keys.state_dim),
                 keys.action_key.empty() ? "-" : keys.action_key, dims(keys.action_dim));
}

std::string MisplacedFileHint(const std::string& root, const std::string& expected) {
  std::error_code ec;
  const fs::path rel = fs::path(expected).lexically_relative(root);
  if (rel.empty() || *rel.begin() == "..") return "";
  std::vector<std::string> want;
  for (const auto& part : rel) want.push_back(part.string());
  if (want.size() < 2) return "";
  // The candidate must end with everything but the first component (e.g. video/ for videos/),
  // or, for deeper layouts, with at least the file name, its chunk and its camera.
  const size_t need = std::min<size_t>(want.size() - 1, 3);
  constexpr int kMaxEntries = 200000, kMaxDepth = 6;
  int entries = 0;
  fs::path best;
  size_t best_shared = 0;
  for (fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied, ec), end;
       !ec && it != end && entries < kMaxEntries; it.increment(ec), ++entries) {
    if (it.depth() == 0 && it->is_directory(ec) && (it->path().filename() == "data" || it->path().filename() == "meta")) {
      it.disable_recursion_pending();
      continue;
    }
    if (it.depth() >= kMaxDepth) it.disable_recursion_pending();
    if (it->path().filename() != want.back() || !it->is_regular_file(ec)) continue;
    const fs::path cand = it->path().lexically_relative(root);
    std::vector<std::string> parts;
    for (const auto& part : cand) parts.push_back(part.string());
    size_t shared = 0;
    while (shared < parts.size() && shared < want.size() &&
           parts[parts.size() - 1 - shared] == want[want.size() - 1 - shared])
      ++shared;
    if (shared >= need && shared > best_shared && cand != rel) {
      best = cand;
      best_shared = shared;
    }
  }
  if (best.empty()) return "";
  return "found " + best.string() + " instead (info.json's video_path gives " + rel.string() + ")";
}

}  // namespace demian::dataset
