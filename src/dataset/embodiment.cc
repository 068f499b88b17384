#include "dataset/embodiment.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/log.h"
#include "common/paths.h"
#include "common/text.h"

namespace demian::dataset {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Preset files are small; anything bigger is not a preset.
constexpr uintmax_t kMaxPresetBytes = 1 << 20;

// How a preset claims datasets. Kept out of Embodiment: only resolution needs it.
struct MatchRules {
  std::vector<std::string> robot_types;      // exact info.robot_type values
  std::vector<std::string> state_names_any;  // any state name contains one (case-insensitive)
  std::vector<std::string> state_names_all;  // every one is exactly some state name
  bool Empty() const { return robot_types.empty() && state_names_any.empty() && state_names_all.empty(); }
};

struct Preset {
  Embodiment embodiment;
  MatchRules match;
  bool joints_from_names = false;  // generic: one joint per state name (except the gripper)
};

// Typed access to a JSON object with errors that name the file and the dotted key.
class Reader {
 public:
  Reader(std::string file) : file_(std::move(file)) {}

  Status Error(const std::string& key, const std::string& what) const {
    return Status::Corrupt(file_ + ": key '" + key + "': " + what);
  }

  Status Object(const json& j, const std::string& key) const {
    if (!j.is_object()) return Error(key, "expected an object");
    return Status::Ok();
  }

  Status String(const json& obj, const std::string& key, const std::string& path, std::string* out) const {
    auto it = obj.find(key);
    if (it == obj.end()) return Status::Ok();
    if (!it->is_string()) return Error(path, "expected a string");
    *out = it->get<std::string>();
    return Status::Ok();
  }

  Status Number(const json& obj, const std::string& key, const std::string& path, double* out) const {
    auto it = obj.find(key);
    if (it == obj.end()) return Status::Ok();
    if (!it->is_number()) return Error(path, "expected a number");
    double v = it->get<double>();
    if (!std::isfinite(v)) return Error(path, "expected a finite number");
    *out = v;
    return Status::Ok();
  }

  Status Index(const json& j, const std::string& path, int* out) const {
    if (!j.is_number_integer() && !j.is_number_unsigned()) return Error(path, "expected a non-negative integer");
    int64_t v = j.get<int64_t>();
    if (v < 0 || v > 1'000'000) return Error(path, "expected a non-negative integer below 1000000");
    *out = static_cast<int>(v);
    return Status::Ok();
  }

  Status Strings(const json& obj, const std::string& key, const std::string& path,
                 std::vector<std::string>* out) const {
    auto it = obj.find(key);
    if (it == obj.end()) return Status::Ok();
    if (it->is_string()) {  // a single string is accepted for a one-element list
      out->push_back(it->get<std::string>());
      return Status::Ok();
    }
    if (!it->is_array()) return Error(path, "expected a list of strings");
    for (const auto& e : *it) {
      if (!e.is_string()) return Error(path, "expected a list of strings");
      out->push_back(e.get<std::string>());
    }
    return Status::Ok();
  }

  Status Source(const json& obj, const std::string& path, std::string* out) const {
    DEMIAN_RETURN_IF_ERROR(String(obj, "source", path + ".source", out));
    if (*out != "state" && *out != "action") return Error(path + ".source", "expected \"state\" or \"action\"");
    return Status::Ok();
  }

  Status Vector(const json& obj, const std::string& key, size_t want, std::optional<VectorRef>* out) const {
    auto it = obj.find(key);
    if (it == obj.end() || it->is_null()) return Status::Ok();
    DEMIAN_RETURN_IF_ERROR(Object(*it, key));
    VectorRef ref;
    DEMIAN_RETURN_IF_ERROR(Source(*it, key, &ref.source));
    auto idx = it->find("indices");
    if (idx == it->end() || !idx->is_array()) return Error(key + ".indices", "expected a list of " + std::to_string(want) + " indices");
    for (const auto& e : *idx) {
      int v = 0;
      DEMIAN_RETURN_IF_ERROR(Index(e, key + ".indices", &v));
      ref.indices.push_back(v);
    }
    if (ref.indices.size() != want) {
      return Error(key + ".indices", "expected " + std::to_string(want) + " indices, got " +
                                         std::to_string(ref.indices.size()));
    }
    *out = std::move(ref);
    return Status::Ok();
  }

 private:
  std::string file_;
};

Status ParseGripper(const Reader& r, const json& g, GripperSpec* out) {
  DEMIAN_RETURN_IF_ERROR(r.Object(g, "gripper"));
  GripperSpec spec;
  DEMIAN_RETURN_IF_ERROR(r.Source(g, "gripper", &spec.source));
  if (auto it = g.find("index"); it != g.end()) DEMIAN_RETURN_IF_ERROR(r.Index(*it, "gripper.index", &spec.index));
  DEMIAN_RETURN_IF_ERROR(r.String(g, "name_contains", "gripper.name_contains", &spec.name_contains));
  if (spec.index < 0 && spec.name_contains.empty()) {
    return r.Error("gripper", "needs \"index\" or \"name_contains\"");
  }
  DEMIAN_RETURN_IF_ERROR(r.Number(g, "open_value", "gripper.open_value", &spec.open_value));
  DEMIAN_RETURN_IF_ERROR(r.Number(g, "closed_value", "gripper.closed_value", &spec.closed_value));
  DEMIAN_RETURN_IF_ERROR(r.Number(g, "close_below", "gripper.close_below", &spec.close_below));
  DEMIAN_RETURN_IF_ERROR(r.Number(g, "open_above", "gripper.open_above", &spec.open_above));
  std::string normalise = "values";
  DEMIAN_RETURN_IF_ERROR(r.String(g, "normalise", "gripper.normalise", &normalise));
  if (normalise == "episode_range") {
    spec.normalise_episode_range = true;
  } else if (normalise != "values") {
    return r.Error("gripper.normalise", "expected \"values\" or \"episode_range\"");
  }
  if (spec.open_value == spec.closed_value) return r.Error("gripper.open_value", "must differ from closed_value");
  if (!(0 <= spec.close_below && spec.close_below <= spec.open_above && spec.open_above <= 1)) {
    return r.Error("gripper.close_below", "need 0 <= close_below <= open_above <= 1");
  }
  *out = std::move(spec);
  return Status::Ok();
}

Result<Preset> ParsePreset(const std::string& file, const json& j) {
  Reader r(file);
  if (!j.is_object()) return Status::Corrupt(file + ": expected a JSON object at the top level");
  Preset p;
  Embodiment& e = p.embodiment;
  e.file = file;
  auto name = j.find("name");
  if (name == j.end()) return r.Error("name", "missing (every preset needs a name)");
  if (!name->is_string() || name->get<std::string>().empty()) return r.Error("name", "expected a non-empty string");
  e.name = name->get<std::string>();

  if (auto m = j.find("match"); m != j.end()) {
    DEMIAN_RETURN_IF_ERROR(r.Object(*m, "match"));
    DEMIAN_RETURN_IF_ERROR(r.Strings(*m, "robot_type", "match.robot_type", &p.match.robot_types));
    DEMIAN_RETURN_IF_ERROR(r.Strings(*m, "state_names_any", "match.state_names_any", &p.match.state_names_any));
    DEMIAN_RETURN_IF_ERROR(r.Strings(*m, "state_names_all", "match.state_names_all", &p.match.state_names_all));
  }
  DEMIAN_RETURN_IF_ERROR(r.Vector(j, "eef_pos", 3, &e.eef_pos));
  DEMIAN_RETURN_IF_ERROR(r.Vector(j, "eef_quat", 4, &e.eef_quat));
  if (auto g = j.find("gripper"); g != j.end() && !g->is_null()) {
    GripperSpec spec;
    DEMIAN_RETURN_IF_ERROR(ParseGripper(r, *g, &spec));
    e.gripper = std::move(spec);
  }
  if (auto js = j.find("joints"); js != j.end()) {
    if (js->is_string() && js->get<std::string>() == "from_state_names") {
      p.joints_from_names = true;
    } else if (!js->is_array()) {
      return r.Error("joints", "expected a list of joints or \"from_state_names\"");
    } else {
      for (size_t i = 0; i < js->size(); ++i) {
        const json& jj = (*js)[i];
        std::string path = "joints[" + std::to_string(i) + "]";
        DEMIAN_RETURN_IF_ERROR(r.Object(jj, path));
        JointSpec spec;
        DEMIAN_RETURN_IF_ERROR(r.String(jj, "name", path + ".name", &spec.name));
        if (spec.name.empty()) return r.Error(path + ".name", "missing");
        auto idx = jj.find("index");
        if (idx == jj.end()) return r.Error(path + ".index", "missing");
        DEMIAN_RETURN_IF_ERROR(r.Index(*idx, path + ".index", &spec.index));
        spec.positive_word = "increases";
        spec.negative_word = "decreases";
        DEMIAN_RETURN_IF_ERROR(r.String(jj, "positive", path + ".positive", &spec.positive_word));
        DEMIAN_RETURN_IF_ERROR(r.String(jj, "negative", path + ".negative", &spec.negative_word));
        e.joints.push_back(std::move(spec));
      }
    }
  }
  if (auto hs = j.find("hands"); hs != j.end() && !hs->is_null()) {
    if (!hs->is_array()) return r.Error("hands", "expected a list of {\"side\", \"pos\"}");
    for (size_t i = 0; i < hs->size(); ++i) {
      const json& h = (*hs)[i];
      std::string path = "hands[" + std::to_string(i) + "]";
      DEMIAN_RETURN_IF_ERROR(r.Object(h, path));
      HandSpec spec;
      DEMIAN_RETURN_IF_ERROR(r.String(h, "side", path + ".side", &spec.side));
      if (spec.side != "left" && spec.side != "right") return r.Error(path + ".side", "expected \"left\" or \"right\"");
      std::optional<VectorRef> pos;
      DEMIAN_RETURN_IF_ERROR(r.Vector(h, "pos", 3, &pos));
      if (!pos) return r.Error(path + ".pos", "missing");
      spec.pos = std::move(*pos);
      e.hands.push_back(std::move(spec));
    }
  }
  if (auto hd = j.find("head"); hd != j.end() && !hd->is_null()) {
    DEMIAN_RETURN_IF_ERROR(r.Object(*hd, "head"));
    std::optional<VectorRef> pos, quat;
    DEMIAN_RETURN_IF_ERROR(r.Vector(*hd, "pos", 3, &pos));
    DEMIAN_RETURN_IF_ERROR(r.Vector(*hd, "quat", 4, &quat));
    if (!pos || !quat) return r.Error("head", "needs both \"pos\" and \"quat\"");
    e.head = HeadSpec{std::move(*pos), std::move(*quat)};
  }
  if (auto k = j.find("kinematics"); k != j.end() && !k->is_null()) {
    DEMIAN_ASSIGN_OR_RETURN(e.kinematics, ParseKinematicChain(*k, file));
  }
  if (auto a = j.find("axes"); a != j.end()) {
    DEMIAN_RETURN_IF_ERROR(r.Object(*a, "axes"));
    struct Axis {
      const char* key;
      std::string* pos;
      std::string* neg;
    } axes[] = {{"x", &e.pos_x, &e.neg_x}, {"y", &e.pos_y, &e.neg_y}, {"z", &e.pos_z, &e.neg_z}};
    for (const auto& ax : axes) {
      std::vector<std::string> words;
      DEMIAN_RETURN_IF_ERROR(r.Strings(*a, ax.key, std::string("axes.") + ax.key, &words));
      if (words.empty() && !a->contains(ax.key)) continue;
      if (words.size() != 2) return r.Error(std::string("axes.") + ax.key, "expected [positive word, negative word]");
      *ax.pos = words[0];
      *ax.neg = words[1];
    }
  }
  if (auto m = j.find("motion"); m != j.end()) {
    DEMIAN_RETURN_IF_ERROR(r.Object(*m, "motion"));
    struct Field {
      const char* key;
      double* value;
    } fields[] = {{"smoothing_seconds", &e.smoothing_seconds},
                  {"motion_fraction", &e.motion_fraction},
                  {"min_displacement", &e.min_displacement},
                  {"min_segment_seconds", &e.min_segment_seconds}};
    for (const auto& f : fields) {
      std::string path = std::string("motion.") + f.key;
      DEMIAN_RETURN_IF_ERROR(r.Number(*m, f.key, path, f.value));
      if (*f.value < 0) return r.Error(path, "must not be negative");
    }
  }
  return p;
}

Result<Preset> LoadPreset(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return Status::NotFound(path + ": embodiment preset not found");
  uintmax_t size = fs::file_size(path, ec);
  if (ec) return Status::Io(path + ": " + ec.message());
  if (size > kMaxPresetBytes) return Status::Corrupt(path + ": too large for an embodiment preset (> 1 MiB)");
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Io(path + ": cannot open");
  std::stringstream buf;
  buf << in.rdbuf();
  json j = json::parse(buf.str(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Status::Corrupt(path + ": not valid JSON");
  return ParsePreset(path, j);
}

bool MatchesRobotType(const MatchRules& m, const Info& info) {
  if (info.robot_type.empty()) return false;
  return std::find(m.robot_types.begin(), m.robot_types.end(), info.robot_type) != m.robot_types.end();
}

bool MatchesStateNames(const MatchRules& m, const Info& info) {
  if (m.state_names_any.empty() && m.state_names_all.empty()) return false;
  for (const auto& want : m.state_names_all) {
    if (std::find(info.state_names.begin(), info.state_names.end(), want) == info.state_names.end()) return false;
  }
  if (m.state_names_any.empty()) return true;
  for (const auto& want : m.state_names_any) {
    std::string w = Lower(want);
    for (const auto& name : info.state_names) {
      if (Lower(name).find(w) != std::string::npos) return true;
    }
  }
  return false;
}

int Dim(const Info& info, const std::string& source) { return source == "action" ? info.action_dim : info.state_dim; }

// Resolves name-based fields and checks every index fits the dataset (when its dims are known).
Result<Embodiment> Bind(Preset p, const Info& info) {
  Embodiment& e = p.embodiment;
  const std::string& who = e.file.empty() ? e.name : e.file;
  if (e.gripper && e.gripper->index < 0) {
    const auto& names = e.gripper->source == "action" ? info.action_names : info.state_names;
    std::string want = Lower(e.gripper->name_contains);
    for (size_t i = 0; i < names.size(); ++i) {
      if (Lower(names[i]).find(want) != std::string::npos) {
        e.gripper->index = static_cast<int>(i);
        break;
      }
    }
    if (e.gripper->index < 0) {
      spdlog::info("embodiment {}: no {} name contains '{}': no gripper", e.name, e.gripper->source,
                   e.gripper->name_contains);
      e.gripper.reset();
    }
  }
  if (p.joints_from_names) {
    for (size_t i = 0; i < info.state_names.size(); ++i) {
      if (e.gripper && e.gripper->source == "state" && e.gripper->index == static_cast<int>(i)) continue;
      e.joints.push_back({info.state_names[i], static_cast<int>(i), "increases", "decreases"});
    }
  }
  auto check = [&](const std::string& source, int index, const std::string& what) -> Status {
    int dim = Dim(info, source);
    if (dim > 0 && index >= dim) {
      return Status::InvalidArgument(who + ": " + what + " index " + std::to_string(index) + " is outside the dataset's " +
                                     source + " vector (" + std::to_string(dim) + " values)");
    }
    return Status::Ok();
  };
  for (const auto* ref : {&e.eef_pos, &e.eef_quat}) {
    if (!*ref) continue;
    for (int i : (*ref)->indices) DEMIAN_RETURN_IF_ERROR(check((*ref)->source, i, ref == &e.eef_pos ? "eef_pos" : "eef_quat"));
  }
  if (e.gripper) DEMIAN_RETURN_IF_ERROR(check(e.gripper->source, e.gripper->index, "gripper"));
  for (const auto& h : e.hands) {
    for (int i : h.pos.indices) DEMIAN_RETURN_IF_ERROR(check(h.pos.source, i, h.side + " hand"));
  }
  if (e.head) {
    for (int i : e.head->pos.indices) DEMIAN_RETURN_IF_ERROR(check(e.head->pos.source, i, "head pos"));
    for (int i : e.head->quat.indices) DEMIAN_RETURN_IF_ERROR(check(e.head->quat.source, i, "head quat"));
  }
  for (const auto& jt : e.joints) DEMIAN_RETURN_IF_ERROR(check("state", jt.index, "joint " + jt.name));
  if (e.kinematics) {
    if (std::string why = ChainMismatch(*e.kinematics, info.state_dim, info.state_names); !why.empty()) {
      spdlog::warn("embodiment {}: forward kinematics not used: {}", e.name, why);
      e.kinematics.reset();
    }
  }
  return std::move(e);
}

Preset BuiltinGeneric() {
  Preset p;
  p.embodiment.name = "generic";
  GripperSpec g;
  g.name_contains = "gripper";
  g.normalise_episode_range = true;
  p.embodiment.gripper = g;
  p.joints_from_names = true;
  return p;
}

std::vector<std::string> PresetFiles(const std::string& dir) {
  std::vector<std::string> files;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->path().extension() == ".json") files.push_back(it->path().string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

std::string PresetsDir() {
  const char* env = std::getenv("DEMIAN_PRESETS");
  if (env && *env) return env;
  return DataDir() + "/presets/embodiments";
}

Result<Embodiment> LoadEmbodiment(const std::string& path) {
  DEMIAN_ASSIGN_OR_RETURN(Preset p, LoadPreset(path));
  return std::move(p.embodiment);
}

Result<Embodiment> ResolveEmbodiment(const Info& info, const std::string& override_name_or_path) {
  const std::string dir = PresetsDir();
  if (!override_name_or_path.empty()) {
    const std::string& o = override_name_or_path;
    bool is_path = o.find('/') != std::string::npos || (o.size() > 5 && o.compare(o.size() - 5, 5, ".json") == 0);
    std::string path = is_path ? o : dir + "/" + o + ".json";
    auto p = LoadPreset(path);
    if (!p.ok()) {
      if (p.status().code() != StatusCode::kNotFound) return p.status();
      std::string names;
      for (const auto& f : PresetFiles(dir)) names += (names.empty() ? "" : ", ") + fs::path(f).stem().string();
      return Status::InvalidArgument("--embodiment " + o + ": no such preset " + (is_path ? "file" : "in " + dir) +
                                     " (presets: " + (names.empty() ? "none" : names) + ")");
    }
    return Bind(std::move(p).value(), info);
  }

  std::vector<Preset> presets;
  std::optional<Preset> generic;
  for (const auto& f : PresetFiles(dir)) {
    DEMIAN_ASSIGN_OR_RETURN(Preset p, LoadPreset(f));
    if (fs::path(f).stem() == "generic") {
      generic = std::move(p);
    } else {
      presets.push_back(std::move(p));
    }
  }
  for (auto& p : presets) {
    if (MatchesRobotType(p.match, info)) return Bind(std::move(p), info);
  }
  for (auto& p : presets) {
    if (MatchesStateNames(p.match, info)) return Bind(std::move(p), info);
  }
  if (!generic) {
    spdlog::warn("no {}/generic.json: using the built-in generic embodiment", dir);
    generic = BuiltinGeneric();
  }
  return Bind(std::move(*generic), info);
}

namespace {

bool RawValue(const GripperSpec& g, const FrameData& f, int64_t frame, double* out) {
  bool action = g.source == "action";
  int dim = action ? f.action_dim : f.state_dim;
  const auto& v = action ? f.action : f.state;
  if (g.index < 0 || g.index >= dim || frame < 0 || frame >= f.frames) return false;
  size_t at = static_cast<size_t>(frame) * dim + g.index;
  if (at >= v.size()) return false;
  *out = v[at];
  return std::isfinite(*out);
}

// Maps raw values to openings given the value meaning "open" and the one meaning "closed".
double Normalise(double v, double open, double closed) {
  return std::clamp((v - closed) / (open - closed), 0.0, 1.0);
}

}  // namespace

std::vector<double> Embodiment::GripperOpenings(const FrameData& f) const {
  if (!gripper || f.frames <= 0) return {};
  const GripperSpec& g = *gripper;
  std::vector<double> raw(static_cast<size_t>(f.frames));
  for (int64_t i = 0; i < f.frames; ++i) {
    if (!RawValue(g, f, i, &raw[i])) return {};
  }
  double open = g.open_value, closed = g.closed_value;
  if (g.normalise_episode_range) {
    auto [lo, hi] = std::minmax_element(raw.begin(), raw.end());
    // A gripper that never moves says nothing about grasps; relative to its own range every
    // value would be noise.
    if (*hi - *lo <= 1e-9 * std::max(1.0, std::abs(*hi))) return {};
    bool open_is_high = g.open_value > g.closed_value;
    open = open_is_high ? *hi : *lo;
    closed = open_is_high ? *lo : *hi;
  }
  for (double& v : raw) v = Normalise(v, open, closed);
  return raw;
}

std::optional<double> Embodiment::GripperOpening(const FrameData& f, int64_t frame) const {
  if (!gripper) return std::nullopt;
  if (gripper->normalise_episode_range) {
    std::vector<double> all = GripperOpenings(f);
    if (all.empty() || frame < 0 || frame >= static_cast<int64_t>(all.size())) return std::nullopt;
    return all[static_cast<size_t>(frame)];
  }
  double v = 0;
  if (!RawValue(*gripper, f, frame, &v)) return std::nullopt;
  return Normalise(v, gripper->open_value, gripper->closed_value);
}

}  // namespace demian::dataset
