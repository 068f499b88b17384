#include "annotate/prompts.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/aspects.h"
#include "common/hash.h"
#include "common/paths.h"

namespace demian::annotate {

namespace fs = std::filesystem;

namespace {

// Bumped when the way prompts are assembled into requests changes. "layout-v1" is the inline
// layout's and must stay as it is: stores annotated with it resume with --prompt-layout inline.
constexpr const char* kInlineLayoutVersion = "layout-v1";
constexpr const char* kSharedLayoutVersion = "layout-shared-v1";


Result<std::string> ReadText(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  if (!f) return Status::NotFound("prompt file not found: " + p.string());
  std::stringstream ss;
  ss << f.rdbuf();
  std::string s = ss.str();
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
  if (s.empty()) return Status::InvalidArgument("prompt file is empty: " + p.string());
  return s;
}

std::string Substitute(std::string s, int max_sentences) {
  const std::string key = "{max_sentences}";
  for (size_t pos; (pos = s.find(key)) != std::string::npos;) s.replace(pos, key.size(), std::to_string(max_sentences));
  return s;
}

}  // namespace

Result<PromptSet> LoadPrompts(const std::string& name_or_dir, const std::vector<std::string>& aspects,
                              int max_sentences, PromptLayout layout) {
  PromptSet set;
  set.name = name_or_dir;
  fs::path dir = name_or_dir;
  if (name_or_dir == "robot" || name_or_dir == "egocentric") dir = fs::path(DataDir()) / "prompts" / name_or_dir;
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return Status::NotFound("prompt set '" + name_or_dir + "' not found (expected robot, egocentric or a directory): " +
                            dir.string());
  set.dir = dir.string();
  DEMIAN_ASSIGN_OR_RETURN(std::string system, ReadText(dir / "system.txt"));
  set.system = Substitute(system, max_sentences);
  set.layout = layout;
  const char* version = kInlineLayoutVersion;
  if (layout == PromptLayout::kShared) {
    version = kSharedLayoutVersion;
    // Every aspect of the set, whatever --aspects selects: the system text (and so the hashes)
    // must not change with the selection, or a run over fewer aspects would redo finished ones.
    set.system += "\n\nEach call asks about one of these aspects of the clip:";
    for (const auto& a : AllAspects()) {
      DEMIAN_ASSIGN_OR_RETURN(std::string text, ReadText(dir / (a + ".txt")));
      set.system += "\n\n" + AspectWords(a) + ": " + Substitute(text, max_sentences);
    }
    for (const auto& a : aspects)
      set.aspect[a] = "Answer about the " + AspectWords(a) + " of this clip, as its description above says.";
  } else {
    for (const auto& a : aspects) {
      DEMIAN_ASSIGN_OR_RETURN(std::string text, ReadText(dir / (a + ".txt")));
      set.aspect[a] = Substitute(text, max_sentences);
    }
  }
  for (const auto& a : aspects)
    set.aspect_hash[a] = Sha256Hex(std::string(version) + "\n" + set.system + "\n" + set.aspect[a]).substr(0, 16);
  return set;
}

}  // namespace demian::annotate
