#include "learn/vocab.h"

#include <cctype>

namespace demian::learn {

std::vector<std::string> Words(std::string_view text) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : text) {
    unsigned char u = static_cast<unsigned char>(c);
    if (u < 128 && std::isalnum(u)) {
      cur.push_back(static_cast<char>(std::tolower(u)));
    } else if (!cur.empty()) {
      out.push_back(std::move(cur));
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

Vocab::Vocab() {
  for (const char* w : {"<pad>", "<unk>", "<bos>", "<eos>"}) {
    ids_.emplace(w, static_cast<int>(words_.size()));
    words_.emplace_back(w);
  }
}

Vocab Vocab::Build(const std::vector<std::string>& texts) { return Vocab().Extended(texts); }

Vocab Vocab::Extended(const std::vector<std::string>& texts) const {
  Vocab v = *this;
  for (const auto& t : texts)
    for (auto& w : Words(t))
      if (v.ids_.emplace(w, static_cast<int>(v.words_.size())).second) v.words_.push_back(w);
  return v;
}

int Vocab::Id(std::string_view word) const {
  auto it = ids_.find(word);
  return it == ids_.end() ? kUnk : it->second;
}

const std::string& Vocab::Word(int id) const {
  return id >= 0 && id < size() ? words_[static_cast<size_t>(id)] : words_[kUnk];
}

std::vector<int> Vocab::Encode(std::string_view text) const {
  std::vector<int> ids;
  for (const auto& w : Words(text)) ids.push_back(Id(w));
  return ids;
}

nlohmann::json Vocab::ToJson() const { return words_; }

Result<Vocab> Vocab::FromJson(const nlohmann::json& j) {
  if (!j.is_array() || j.size() < kReserved) return Status::Corrupt("vocabulary: expected an array of words");
  Vocab v;
  for (size_t i = 0; i < j.size(); ++i) {
    if (!j[i].is_string()) return Status::Corrupt("vocabulary: entry " + std::to_string(i) + " is not a string");
    std::string w = j[i].get<std::string>();
    if (i < kReserved) {
      if (w != v.words_[i]) return Status::Corrupt("vocabulary: reserved word " + std::to_string(i) + " is '" + w + "'");
      continue;
    }
    if (!v.ids_.emplace(w, static_cast<int>(v.words_.size())).second)
      return Status::Corrupt("vocabulary: duplicate word '" + w + "'");
    v.words_.push_back(std::move(w));
  }
  return v;
}

PromptParts SplitPrompt(std::string_view prompt, const std::vector<std::string>& tasks) {
  size_t best = 0;
  bool found = false;
  for (const auto& t : tasks) {
    if (t.size() < best || t.empty() || prompt.substr(0, t.size()) != t) continue;
    if (prompt.size() > t.size() && prompt[t.size()] != ' ') continue;
    best = t.size();
    found = true;
  }
  if (!found) return {std::string(prompt), ""};
  std::string_view rest = prompt.substr(best);
  while (!rest.empty() && rest.front() == ' ') rest.remove_prefix(1);
  return {std::string(prompt.substr(0, best)), std::string(rest)};
}

}  // namespace demian::learn
