// vocab.h — the word vocabulary of a policy's prompts, and how a prompt becomes task and
// annotation tokens.
//
// A prompt is the task description, optionally followed by one annotation (`demian mix` and
// `demian serve` put the caption after the task, separated by a space). Words are maximal runs
// of ASCII letters and digits, lower-cased; other characters separate words. The vocabulary is
// built from the training prompts and saved with the checkpoint (ToJson/FromJson), so a
// served policy tokenises exactly as training did. Ids 0..3 are reserved: kPad, kUnk (a word
// not seen in training), kBos (starts every prompt; the seed's Figure 3 token), kEos.
//
// SplitPrompt separates the task from the annotation by the longest known task text that the
// prompt starts with (the training tasks are stored too); a prompt that starts with no known
// task is all task.
//
// Thread-safety: immutable after construction; const methods are safe from any thread.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::learn {

std::vector<std::string> Words(std::string_view text);

class Vocab {
 public:
  static constexpr int kPad = 0, kUnk = 1, kBos = 2, kEos = 3, kReserved = 4;

  Vocab();
  // Every word of `texts`, ids in order of first appearance after the reserved ones.
  static Vocab Build(const std::vector<std::string>& texts);
  // This vocabulary with the words of `texts` it lacks appended (existing ids unchanged).
  Vocab Extended(const std::vector<std::string>& texts) const;

  int size() const { return static_cast<int>(words_.size()); }
  int Id(std::string_view word) const;                // kUnk when unknown
  const std::string& Word(int id) const;              // "<unk>" for an id out of range
  std::vector<int> Encode(std::string_view text) const;

  nlohmann::json ToJson() const;                      // the word list, by id
  // Errors: Corrupt when the list is not an array of distinct strings starting with the
  // reserved words.
  static Result<Vocab> FromJson(const nlohmann::json& j);

 private:
  std::vector<std::string> words_;
  std::map<std::string, int, std::less<>> ids_;
};

struct PromptParts {
  std::string task;
  std::string annotation;  // "" when the prompt is the task alone
};

// Splits `prompt` by the longest of `tasks` it starts with (followed by the end or a space).
PromptParts SplitPrompt(std::string_view prompt, const std::vector<std::string>& tasks);

}  // namespace demian::learn
