#include "dataset/ep_meta.h"

#include <set>
#include <string>

namespace demian::dataset {
namespace {

std::string StringAt(const nlohmann::json& obj, const char* key) {
  auto it = obj.is_object() ? obj.find(key) : obj.end();
  return obj.is_object() && it != obj.end() && it->is_string() ? it->get<std::string>() : "";
}

}  // namespace

EpisodeMeta ParseRoboCasaEpMeta(nlohmann::json j) {
  if (j.is_string()) {  // some exporters double-encode the attribute
    auto inner = nlohmann::json::parse(j.get<std::string>(), nullptr, false);
    if (!inner.is_discarded()) j = inner;
  }
  EpisodeMeta m;
  m.raw = j;
  if (!j.is_object()) return m;
  if (auto it = j.find("scene"); it != j.end() && it->is_string()) {
    m.scene = it->get<std::string>();
  } else {
    for (const char* k : {"layout_id", "style_id"}) {
      auto v = j.find(k);
      if (v == j.end() || v->is_null()) continue;
      std::string text =
          v->is_string() ? v->get<std::string>() : v->dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
      m.scene += (m.scene.empty() ? "" : ", ") + std::string(k[0] == 'l' ? "layout " : "style ") + text;
    }
  }
  if (auto it = j.find("object_cfgs"); it != j.end() && it->is_array()) {
    for (const auto& cfg : *it) {
      if (!cfg.is_object()) continue;
      std::string name;
      if (auto info = cfg.find("info"); info != cfg.end() && info->is_object()) name = StringAt(*info, "cat");
      for (const char* k : {"cat", "obj_groups", "name"}) {
        if (name.empty()) name = StringAt(cfg, k);
      }
      if (!name.empty()) m.objects.push_back(name);
    }
  }
  std::set<std::string> seen;
  auto add = [&](const std::string& f) {
    if (!f.empty() && seen.insert(f).second) m.fixtures.push_back(f);
  };
  if (auto it = j.find("fixture_refs"); it != j.end() && it->is_object()) {
    for (const auto& [role, v] : it->items()) {
      if (v.is_string()) add(v.get<std::string>());
    }
  }
  if (auto it = j.find("fixtures"); it != j.end()) {
    if (it->is_object()) {
      for (const auto& [name, v] : it->items()) add(name);
    } else if (it->is_array()) {
      for (const auto& v : *it) {
        if (v.is_string()) add(v.get<std::string>());
        else if (v.is_object()) add(StringAt(v, "name"));
      }
    }
  }
  return m;
}

}  // namespace demian::dataset
