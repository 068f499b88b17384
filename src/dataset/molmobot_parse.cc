#include "dataset/molmobot_parse.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

namespace demian::dataset::molmobot {
namespace {

using nlohmann::json;

constexpr int kMaxWidth = 4096;
constexpr int kMaxJsonDepth = 256;

bool IsIdentChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

// Copies `text`, replacing the bare tokens Infinity, -Infinity and NaN outside strings by null.
// *depth gets the deepest nesting of arrays/objects.
std::string ReplaceNonFinite(std::string_view text, int* depth) {
  int level = 0;
  *depth = 0;
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < text.size()) {
        out += text[++i];
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
      out += c;
      continue;
    }
    if (c == '[' || c == '{') *depth = std::max(*depth, ++level);
    if (c == ']' || c == '}') --level;
    // A bare Infinity / -Infinity / NaN token starting at i, or 0.
    auto token_length = [&]() -> size_t {
      if (i > 0 && IsIdentChar(text[i - 1])) return 0;
      size_t start = i + (c == '-' ? 1 : 0);
      for (std::string_view token : {std::string_view("Infinity"), std::string_view("NaN")}) {
        if (c == '-' && token == "NaN") continue;
        size_t end = start + token.size();
        if (text.compare(start, token.size(), token) == 0 && (end == text.size() || !IsIdentChar(text[end]))) {
          return end - i;
        }
      }
      return 0;
    };
    if (size_t n = token_length(); n > 0) {
      out += "null";
      i += n - 1;
    } else {
      out += c;
    }
  }
  return out;
}

std::string Readable(std::string s) {
  for (char& c : s) {
    if (c == '_' || c == '-') c = ' ';
  }
  return s;
}

std::string StringAt(const json& j, const char* key) {
  auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

std::optional<int64_t> IntFromKey(const std::string& key) {
  int64_t v = 0;
  auto [p, ec] = std::from_chars(key.data(), key.data() + key.size(), v);
  if (ec != std::errc() || p != key.data() + key.size()) return std::nullopt;
  return v;
}

}  // namespace

std::string_view TrimNul(std::string_view bytes) {
  size_t n = bytes.find('\0');
  return n == std::string_view::npos ? bytes : bytes.substr(0, n);
}

Result<json> ParseLenientJson(std::string_view text) {
  if (text.size() > kMaxJsonBytes) {
    return Status::Corrupt("JSON text of " + std::to_string(text.size()) + " bytes exceeds the " +
                           std::to_string(kMaxJsonBytes) + "-byte bound");
  }
  if (text.find_first_not_of(" \t\r\n") == std::string_view::npos) return Status::Corrupt("empty, expected JSON");
  int depth = 0;
  std::string fixed = ReplaceNonFinite(text, &depth);
  if (depth > kMaxJsonDepth)
    return Status::Corrupt("JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");
  try {
    return json::parse(fixed);
  } catch (const json::exception& e) {
    return Status::Corrupt(std::string("not JSON (") + e.what() + ")");
  }
}

int VectorLayout::width() const {
  int w = 0;
  for (const auto& [key, n] : groups) w += n;
  return w;
}

std::vector<std::string> VectorLayout::Names(const std::string& prefix) const {
  std::vector<std::string> out;
  for (const auto& [key, n] : groups) {
    for (int i = 0; i < n; ++i) out.push_back(prefix + "." + key + "." + std::to_string(i));
  }
  return out;
}

Result<VectorLayout> LayoutOf(const json& row) {
  if (!row.is_object()) return Status::Corrupt(std::string("expected a JSON object, got ") + row.type_name());
  if (row.empty()) return Status::Corrupt("empty object {}");
  VectorLayout layout;
  int total = 0;
  for (const auto& [key, v] : row.items()) {  // nlohmann's object is a std::map: sorted keys
    int width = 0;
    if (v.is_number()) {
      width = 1;
    } else if (v.is_array()) {
      for (const auto& e : v) {
        if (!e.is_number() && !e.is_null()) {
          return Status::Corrupt("key '" + key + "': expected numbers, found " + std::string(e.type_name()));
        }
      }
      width = static_cast<int>(std::min<size_t>(v.size(), kMaxWidth + 1));
    } else {
      return Status::Corrupt("key '" + key + "': expected a number or an array of numbers, got " +
                             std::string(v.type_name()));
    }
    total += width;
    if (total > kMaxWidth) return Status::Corrupt("more than " + std::to_string(kMaxWidth) + " values");
    layout.groups.emplace_back(key, width);
  }
  return layout;
}

Status Flatten(const json& row, const VectorLayout& layout, double* out) {
  if (!row.is_object()) return Status::Corrupt(std::string("expected a JSON object, got ") + row.type_name());
  if (row.size() != layout.groups.size()) {
    return Status::Corrupt("has " + std::to_string(row.size()) + " keys, the first row has " +
                           std::to_string(layout.groups.size()));
  }
  auto number = [](const json& e) {
    return e.is_number() ? e.get<double>() : std::numeric_limits<double>::quiet_NaN();
  };
  int at = 0;
  for (const auto& [key, width] : layout.groups) {
    auto it = row.find(key);
    if (it == row.end()) return Status::Corrupt("key '" + key + "' missing (the first row has it)");
    if (it->is_number() && width == 1) {
      out[at++] = it->get<double>();
      continue;
    }
    if (!it->is_array() || it->size() != static_cast<size_t>(width)) {
      return Status::Corrupt("key '" + key + "': expected " + std::to_string(width) + " numbers as in the first row");
    }
    for (const auto& e : *it) {
      if (!e.is_number() && !e.is_null()) return Status::Corrupt("key '" + key + "': expected numbers");
      out[at++] = number(e);
    }
  }
  return Status::Ok();
}

Status MergeLayout(const json& row, VectorLayout* layout) {
  DEMIAN_ASSIGN_OR_RETURN(VectorLayout add, LayoutOf(row));
  for (const auto& [key, width] : add.groups) {
    auto it = std::lower_bound(layout->groups.begin(), layout->groups.end(), key,
                               [](const std::pair<std::string, int>& g, const std::string& k) { return g.first < k; });
    if (it != layout->groups.end() && it->first == key) {
      if (it->second != width) {
        return Status::Corrupt("key '" + key + "': " + std::to_string(width) + " values, earlier rows have " +
                               std::to_string(it->second));
      }
      continue;
    }
    if (layout->width() + width > kMaxWidth)
      return Status::Corrupt("more than " + std::to_string(kMaxWidth) + " values");
    layout->groups.insert(it, {key, width});
  }
  return Status::Ok();
}

Status FlattenPresent(const json& row, const VectorLayout& layout, double* out, std::vector<bool>* present) {
  if (!row.is_object()) return Status::Corrupt(std::string("expected a JSON object, got ") + row.type_name());
  present->assign(layout.groups.size(), false);
  int at = 0;
  for (size_t g = 0; g < layout.groups.size(); ++g) {
    const auto& [key, width] = layout.groups[g];
    auto it = row.find(key);
    if (it != row.end()) {
      if (it->is_number() && width == 1) {
        out[at] = it->get<double>();
      } else if (it->is_array() && it->size() == static_cast<size_t>(width)) {
        int i = at;
        for (const auto& e : *it) {
          if (!e.is_number() && !e.is_null()) return Status::Corrupt("key '" + key + "': expected numbers");
          out[i++] = e.is_number() ? e.get<double>() : std::numeric_limits<double>::quiet_NaN();
        }
      } else {
        return Status::Corrupt("key '" + key + "': expected " + std::to_string(width) +
                               " numbers as in the other rows");
      }
      (*present)[g] = true;
    }
    at += width;
  }
  return Status::Ok();
}

std::string ReadableObjectName(const std::string& name) {
  std::vector<std::string> words;
  std::string word;
  auto flush = [&] {
    if (word.empty()) return;
    bool digits =
        std::all_of(word.begin(), word.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); });
    bool hex_id = word.size() >= 8 && std::all_of(word.begin(), word.end(),
                                                  [](char c) { return std::isxdigit(static_cast<unsigned char>(c)); });
    if (!digits && !hex_id) words.push_back(word);
    word.clear();
  };
  for (char c : name) {
    if (c == '_' || c == '-' || c == ' ' || c == '/' || c == '.') {
      flush();
    } else {
      word += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
  }
  flush();
  std::string out;
  for (const auto& w : words) out += (out.empty() ? "" : " ") + w;
  return out;
}

double FpsFromPolicyDt(double policy_dt_ms) {
  if (!(policy_dt_ms > 0) || !std::isfinite(policy_dt_ms)) return 0;
  double fps = 1000.0 / policy_dt_ms;
  double r = std::round(fps);
  return r > 0 && std::fabs(fps - r) < 0.01 ? r : fps;
}

SceneInfo ParseObsScene(const json& scene) {
  SceneInfo s;
  if (!scene.is_object()) return s;
  s.task = StringAt(scene, "task_description");
  if (s.task.empty()) s.task = StringAt(scene, "text");
  s.task_type = StringAt(scene, "task_type");
  if (auto it = scene.find("policy_dt_ms"); it != scene.end() && it->is_number()) {
    double dt = it->get<double>();
    if (dt > 0 && std::isfinite(dt)) s.policy_dt_ms = dt;
  }
  if (auto it = scene.find("policy_phases"); it != scene.end() && it->is_object()) {
    for (const auto& [key, v] : it->items()) {
      if (v.is_number_integer()) {
        s.phases[v.get<int64_t>()] = key;  // {name: id}, as get_all_phases() returns
      } else if (v.is_string()) {
        if (auto id = IntFromKey(key)) s.phases[*id] = v.get<std::string>();  // {id: name}
      }
    }
  }
  std::set<std::string> seen;
  auto add = [&](const std::string& name) {
    if (!name.empty() && name.size() <= 200 && seen.insert(name).second) s.objects.push_back(name);
  };
  std::set<std::string> referred;  // referral_expressions keys that gave a name
  if (auto it = scene.find("referral_expressions"); it != scene.end() && it->is_object()) {
    for (const auto& [key, list] : it->items()) {
      // [[expression, probability], ...]; the most probable expression names the object.
      if (!list.is_array()) continue;
      std::string best;
      double best_p = -1;
      for (const auto& e : list) {
        std::string text;
        double p = 0;
        if (e.is_array() && !e.empty() && e[0].is_string()) {
          text = e[0].get<std::string>();
          if (e.size() > 1 && e[1].is_number()) p = e[1].get<double>();
        } else if (e.is_string()) {
          text = e.get<std::string>();
        }
        if (!text.empty() && p > best_p) {
          best = text;
          best_p = p;
        }
      }
      if (!best.empty()) {
        add(best);
        referred.insert(key);
      }
    }
  }
  // object_name / place_receptacle_name are simulator body names ("apple_3"): used only for the
  // roles the referral expressions did not name.
  if (!referred.count("pickup_obj")) add(ReadableObjectName(StringAt(scene, "object_name")));
  if (!referred.count("place_receptacle")) add(ReadableObjectName(StringAt(scene, "place_receptacle_name")));
  if (auto it = scene.find("objects"); it != scene.end() && it->is_array()) {
    for (const auto& o : *it) {
      if (o.is_string()) {
        add(o.get<std::string>());
      } else if (o.is_object()) {
        std::string name = StringAt(o, "category");
        if (name.empty()) name = ReadableObjectName(StringAt(o, "name"));
        add(name);
      }
    }
  }
  for (const char* k : {"robot_name", "robot_type", "robot"}) {
    s.robot_type = StringAt(scene, k);
    if (!s.robot_type.empty()) break;
  }
  return s;
}

std::string PhaseName(int64_t id, const std::map<int64_t, std::string>& phases) {
  if (auto it = phases.find(id); it != phases.end() && !it->second.empty()) return Readable(it->second);
  static const char* const kPlanner[] = {"unknown", "gripper-open", "pregrasp", "grasp",   "gripper-close",
                                         "lift",    "preplace",     "place",    "retreat", "go_home"};
  if (id == -1) return "unknown";
  if (id >= 0 && id < 10) return Readable(kPlanner[id]);
  return "phase " + std::to_string(id);
}

std::vector<LabelSpan> PhaseSpans(const std::vector<int64_t>& ids, int64_t frames,
                                  const std::map<int64_t, std::string>& phases) {
  std::vector<LabelSpan> out;
  const int64_t n = std::min<int64_t>(frames, static_cast<int64_t>(ids.size()));
  for (int64_t i = 0; i < n;) {
    int64_t j = i + 1;
    while (j < n && ids[static_cast<size_t>(j)] == ids[static_cast<size_t>(i)]) ++j;
    out.push_back({i, j, PhaseName(ids[static_cast<size_t>(i)], phases)});
    i = j;
  }
  return out;
}

}  // namespace demian::dataset::molmobot
