// prompts.h — the annotation prompt sets (prompts/robot, prompts/egocentric, or a user DIR).
//
// A set is five text files: system.txt and one per aspect. `{max_sentences}` is substituted.
// Each aspect's hash (SHA-256 of system text + aspect text + the request layout version) is
// stored with every annotation, so a changed prompt is annotated afresh on rerun.
//
// Two layouts of a set in the requests (`demian annotate --prompt-layout`):
//   shared  (default) the system text carries every aspect's definition (all four files of the
//           set, in the fixed order of AllAspects(), whatever --aspects selects); a call's last
//           part names the aspect to answer. Everything but that last part is then the same for
//           the four calls of a segment and for every segment's system text, so a
//           prefix-caching server (vLLM, SGLang, hosted APIs) prefills each segment's frames
//           once and the definitions once per run.
//   inline  the system text is system.txt alone and a call's last part is its aspect's
//           definition (the layout of DeMiAn before the shared one; its hashes are unchanged,
//           so a store annotated that way resumes with --prompt-layout inline).
// Thread-safety: value type.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::annotate {

enum class PromptLayout { kShared, kInline };

struct PromptSet {
  std::string name;    // "robot", "egocentric" or the directory
  std::string dir;
  PromptLayout layout = PromptLayout::kShared;
  std::string system;  // after substitution; with kShared followed by every aspect's definition
  std::map<std::string, std::string> aspect;       // aspect -> the call's instruction
  std::map<std::string, std::string> aspect_hash;  // aspect -> first 16 hex digits of the SHA-256
};

// `name_or_dir`: "robot" | "egocentric" (under DataDir()/prompts) or a directory path.
// kNotFound names the missing file (with kShared every aspect's file is read).
Result<PromptSet> LoadPrompts(const std::string& name_or_dir, const std::vector<std::string>& aspects,
                              int max_sentences, PromptLayout layout = PromptLayout::kShared);

}  // namespace demian::annotate
