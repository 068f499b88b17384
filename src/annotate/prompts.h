// prompts.h — the annotation prompt sets (prompts/robot, prompts/egocentric, or a user DIR).
//
// A set is five text files: system.txt and one per aspect. `{max_sentences}` is substituted.
// Each aspect's hash (SHA-256 of system text + aspect text + the request layout version) is
// stored with every annotation, so a changed prompt is annotated afresh on rerun.
// Thread-safety: value type.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::annotate {

struct PromptSet {
  std::string name;    // "robot", "egocentric" or the directory
  std::string dir;
  std::string system;  // after substitution
  std::map<std::string, std::string> aspect;       // aspect -> instruction
  std::map<std::string, std::string> aspect_hash;  // aspect -> first 16 hex digits of the SHA-256
};

// `name_or_dir`: "robot" | "egocentric" (under DataDir()/prompts) or a directory path.
// kNotFound names the missing file.
Result<PromptSet> LoadPrompts(const std::string& name_or_dir, const std::vector<std::string>& aspects,
                              int max_sentences);

}  // namespace demian::annotate
