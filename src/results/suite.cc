#include "results/suite.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "common/paths.h"
#include "results/results.h"

namespace demian::results {
namespace {

Result<std::vector<std::string>> StringList(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array()) return Status::InvalidArgument(what + " must be a list of strings");
  std::vector<std::string> out;
  for (const auto& e : j) {
    if (!e.is_string()) return Status::InvalidArgument(what + " must be a list of strings");
    out.push_back(e.get<std::string>());
  }
  return out;
}

}  // namespace

Suite DefaultSuite() {
  Suite s;
  s.all_tasks = true;
  s.average = "Avg.";
  return s;
}

Result<Suite> ParseSuite(const nlohmann::json& j, const std::string& name) {
  if (!j.is_object()) return Status::Corrupt(name + ": a suite file is a JSON object");
  Suite s;
  s.name = j.value("name", std::filesystem::path(name).stem().string());
  s.title = j.value("title", "");
  s.kind = j.value("kind", "table");
  if (s.kind != "table" && s.kind != "composite")
    return Status::InvalidArgument(name + ": kind must be \"table\" or \"composite\", not \"" + s.kind + "\"");
  s.all_tasks = j.value("all_tasks", false);
  s.average = j.value("average", "");
  if (j.contains("configurations")) {
    DEMIAN_ASSIGN_OR_RETURN(auto configs, StringList(j["configurations"], name + ": configurations"));
    for (auto& c : configs) s.configurations.push_back(CanonicalCondition(c));
  }
  if (j.contains("columns")) {
    if (!j["columns"].is_array()) return Status::InvalidArgument(name + ": columns must be a list");
    for (const auto& c : j["columns"]) {
      if (!c.is_object() || !c.contains("name") || !c["name"].is_string())
        return Status::InvalidArgument(name + ": every column needs a \"name\"");
      SuiteColumn col;
      col.name = c["name"].get<std::string>();
      col.header = c.value("header", col.name);
      col.group = c.value("group", "");
      std::string what = name + ": column " + col.name;
      if (c.contains("from")) {
        DEMIAN_ASSIGN_OR_RETURN(col.from, StringList(c["from"], what + ": from"));
      }
      if (c.contains("summary_of")) {
        DEMIAN_ASSIGN_OR_RETURN(col.summary_of, StringList(c["summary_of"], what + ": summary_of"));
      }
      if (col.from.empty() == col.summary_of.empty())
        return Status::InvalidArgument(what + ": give exactly one of a non-empty \"from\" or \"summary_of\"");
      s.columns.push_back(std::move(col));
    }
  }
  for (const char* list : {"tasks", "composites"}) {
    auto it = j.find(list);
    if (it == j.end()) continue;
    if (!it->is_array()) return Status::InvalidArgument(name + ": " + list + " must be a list");
    for (const auto& t : *it) {
      if (!t.is_object() || !t.contains("name") || !t["name"].is_string() || !t.contains("text") || !t["text"].is_string())
        return Status::InvalidArgument(name + ": every entry of " + list + " needs a \"name\" and a \"text\"");
      s.legend.push_back({t["name"].get<std::string>(), t["text"].get<std::string>()});
    }
  }
  if (s.kind == "table" && !s.all_tasks && s.columns.empty())
    return Status::InvalidArgument(name + ": a table suite needs \"columns\" or \"all_tasks\": true");
  return s;
}

Result<Suite> LoadSuite(const std::string& name_or_path) {
  std::string path = name_or_path;
  bool builtin = name_or_path.find('/') == std::string::npos && !name_or_path.ends_with(".json");
  if (builtin) path = (std::filesystem::path(DataDir()) / "suites" / (name_or_path + ".json")).string();
  std::ifstream in(path);
  if (!in) {
    if (builtin)
      return Status::NotFound("unknown suite '" + name_or_path + "' (no " + path +
                              "; built-in: robocasa, molmospaces, molmospaces-detail, composite, or a path)");
    return Status::NotFound(path + ": cannot open suite file");
  }
  std::stringstream ss;
  ss << in.rdbuf();
  nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) return Status::Corrupt(path + ": not valid JSON");
  DEMIAN_ASSIGN_OR_RETURN(Suite suite, ParseSuite(j, path));
  if (auto from = j.find("tasks_from"); from != j.end() && from->is_string() && from->get<std::string>() != name_or_path) {
    std::string other = from->get<std::string>();
    // A relative path is relative to this suite file.
    if (other.find('/') != std::string::npos && !std::filesystem::path(other).is_absolute())
      other = (std::filesystem::path(path).parent_path() / other).string();
    DEMIAN_ASSIGN_OR_RETURN(Suite borrowed, LoadSuite(other));
    for (auto& t : borrowed.legend) suite.legend.push_back(std::move(t));
  }
  return suite;
}

std::string TaskLabel(const Suite& suite, const std::string& task_key) {
  auto find = [&](const std::string& text) -> const SuiteTask* {
    for (const auto& t : suite.legend)
      if (t.text == text) return &t;
    return nullptr;
  };
  if (const SuiteTask* t = find(task_key)) return t->name;
  if (size_t slash = task_key.rfind('/'); slash != std::string::npos)
    if (const SuiteTask* t = find(task_key.substr(0, slash))) return t->name + task_key.substr(slash);
  return task_key;
}

Result<std::vector<SuiteColumn>> ResolveColumns(const Suite& suite, const std::vector<std::string>& task_keys) {
  std::vector<SuiteColumn> cols;
  std::set<std::string> names;
  if (suite.all_tasks) {
    for (const auto& k : task_keys) {
      SuiteColumn c;
      c.name = k;
      c.header = TaskLabel(suite, k);
      c.from = {k};
      cols.push_back(c);
      names.insert(k);
    }
  }
  for (const auto& c : suite.columns) {
    if (!names.insert(c.name).second)
      return Status::InvalidArgument("suite " + suite.name + ": column '" + c.name + "' appears twice");
    for (const auto& s : c.summary_of) {
      bool earlier = false;
      for (const auto& e : cols) earlier |= e.name == s;
      if (!earlier)
        return Status::InvalidArgument("suite " + suite.name + ": column '" + c.name + "' summarises '" + s +
                                       "', which is not an earlier column");
    }
    cols.push_back(c);
  }
  if (!suite.average.empty()) {
    SuiteColumn avg;
    avg.name = avg.header = suite.average;
    for (const auto& c : cols)
      if (!c.IsSummary()) avg.summary_of.push_back(c.name);
    if (avg.summary_of.empty()) return Status::InvalidArgument("suite " + suite.name + ": nothing to average");
    if (!names.insert(avg.name).second)
      return Status::InvalidArgument("suite " + suite.name + ": average column '" + avg.name + "' clashes with a column");
    cols.push_back(avg);
  }
  return cols;
}

}  // namespace demian::results
