#include "learn/checkpoint.h"

#include <filesystem>
#include <fstream>
#include <sstream>

namespace demian::learn {

namespace fs = std::filesystem;

namespace {

Result<std::vector<float>> Floats(const nlohmann::json& j, const char* name, size_t n) {
  if (!j.contains(name) || !j[name].is_array() || j[name].size() != n)
    return Status::Corrupt(std::string("normalisation '") + name + "' missing or not " + std::to_string(n) + " numbers");
  std::vector<float> v;
  for (const auto& x : j[name]) {
    if (!x.is_number()) return Status::Corrupt(std::string("normalisation '") + name + "' holds a non-number");
    v.push_back(x.get<float>());
  }
  return v;
}

Result<std::vector<std::string>> Strings(const nlohmann::json& j, const char* name) {
  if (!j.contains(name) || !j[name].is_array()) return Status::Corrupt(std::string("'") + name + "' missing or not a list");
  std::vector<std::string> v;
  for (const auto& x : j[name]) {
    if (!x.is_string()) return Status::Corrupt(std::string("'") + name + "' holds a non-string");
    v.push_back(x.get<std::string>());
  }
  return v;
}

}  // namespace

nlohmann::json CheckpointMeta::ToJson() const {
  return {{"format", "demian-vla/1"},
          {"model", model.ToJson()},
          {"vocab", vocab.ToJson()},
          {"tasks", tasks},
          {"cameras", cameras},
          {"observation_keys", observation_keys},
          {"state_key", state_key},
          {"normalisation",
           {{"state_mean", norm.state_mean}, {"state_std", norm.state_std},
            {"action_mean", norm.action_mean}, {"action_std", norm.action_std}}},
          {"train", train}};
}

Result<CheckpointMeta> CheckpointMeta::FromJson(const nlohmann::json& j) {
  if (!j.is_object() || j.value("format", "") != "demian-vla/1")
    return Status::Corrupt("not a DeMiAn policy config (format demian-vla/1)");
  CheckpointMeta m;
  if (!j.contains("model")) return Status::Corrupt("'model' missing");
  DEMIAN_ASSIGN_OR_RETURN(m.model, ModelConfig::FromJson(j["model"]));
  if (!j.contains("vocab")) return Status::Corrupt("'vocab' missing");
  DEMIAN_ASSIGN_OR_RETURN(m.vocab, Vocab::FromJson(j["vocab"]));
  if (m.vocab.size() != m.model.vocab_size) return Status::Corrupt("vocabulary size differs from model.vocab_size");
  DEMIAN_ASSIGN_OR_RETURN(m.tasks, Strings(j, "tasks"));
  DEMIAN_ASSIGN_OR_RETURN(m.cameras, Strings(j, "cameras"));
  DEMIAN_ASSIGN_OR_RETURN(m.observation_keys, Strings(j, "observation_keys"));
  if (static_cast<int>(m.cameras.size()) != m.model.cameras || m.observation_keys.size() != m.cameras.size())
    return Status::Corrupt("cameras / observation_keys do not match model.cameras");
  m.state_key = j.value("state_key", "observation/state");
  if (!j.contains("normalisation") || !j["normalisation"].is_object()) return Status::Corrupt("'normalisation' missing");
  const auto& n = j["normalisation"];
  const size_t sd = static_cast<size_t>(m.model.state_dim), ad = static_cast<size_t>(m.model.action_dim);
  DEMIAN_ASSIGN_OR_RETURN(m.norm.state_mean, Floats(n, "state_mean", sd));
  DEMIAN_ASSIGN_OR_RETURN(m.norm.state_std, Floats(n, "state_std", sd));
  DEMIAN_ASSIGN_OR_RETURN(m.norm.action_mean, Floats(n, "action_mean", ad));
  DEMIAN_ASSIGN_OR_RETURN(m.norm.action_std, Floats(n, "action_std", ad));
  m.train = j.value("train", nlohmann::json::object());
  return m;
}

Result<CheckpointMeta> ReadCheckpointMeta(const std::string& dir) {
  const fs::path path = fs::path(dir) / "config.json";
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path.string() + ": no policy checkpoint here (run demian train --out " + dir + ")");
  std::stringstream ss;
  ss << in.rdbuf();
  auto j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) return Status::Corrupt(path.string() + ": not JSON");
  auto m = CheckpointMeta::FromJson(j);
  if (!m.ok()) return m.status().WithContext(path.string());
  return m;
}

Result<std::string> LatestStepDir(const std::string& dir) {
  const fs::path latest = fs::path(dir) / "latest";
  std::ifstream in(latest, std::ios::binary);
  if (!in) return Status::NotFound(latest.string() + ": no complete checkpoint yet");
  std::string name;
  std::getline(in, name);
  if (name.empty() || name.find('/') != std::string::npos) return Status::Corrupt(latest.string() + ": bad step name");
  fs::path step = fs::path(dir) / name;
  std::error_code ec;
  if (!fs::exists(step / "model.pt", ec)) return Status::NotFound((step / "model.pt").string() + ": missing");
  return step.string();
}

PromptTokens TokenizePrompt(const Vocab& vocab, const PromptParts& parts, const ModelConfig& model) {
  PromptTokens t;
  auto task = vocab.Encode(parts.task);
  auto cap = vocab.Encode(parts.annotation);
  if (static_cast<int>(task.size()) > model.task_tokens) task.resize(static_cast<size_t>(model.task_tokens));
  if (static_cast<int>(cap.size()) > model.caption_tokens) cap.resize(static_cast<size_t>(model.caption_tokens));
  t.task_words = static_cast<int>(task.size());
  t.caption_words = static_cast<int>(cap.size());
  t.task.assign(static_cast<size_t>(1 + model.task_tokens), Vocab::kPad);
  t.task[0] = Vocab::kBos;
  for (size_t i = 0; i < task.size(); ++i) t.task[i + 1] = task[i];
  t.caption.assign(static_cast<size_t>(model.caption_tokens), Vocab::kPad);
  for (size_t i = 0; i < cap.size(); ++i) t.caption[i] = cap[i];
  return t;
}

}  // namespace demian::learn
