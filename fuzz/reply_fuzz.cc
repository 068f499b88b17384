// reply_fuzz — libFuzzer target for the VLM reply parser/validator (backend/reply.h) and the
// proxy's instructor reply (serve/instructor_reply.h, which parses with the same
// ParseCompletion): bytes from a remote server must never crash, hang or leak, whatever they
// are. The input is used as a whole chat-completions body, and as the assistant's content.
// Invariants checked: every requested aspect lands in exactly one of texts/errors, an accepted
// text is trimmed, non-empty and within the sentence bound, and an annotation the proxy accepts
// has at most two sentences (by the annotator's counter), 600 characters and no line break.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "backend/reply.h"
#include "serve/instructor_reply.h"

namespace {

void Check(const demian::backend::ContentCheck& c, const std::vector<std::string>& aspects, int max_sentences) {
  for (const auto& a : aspects) {
    bool text = c.texts.count(a) > 0, error = c.errors.count(a) > 0;
    if (text == error) std::abort();
    if (text) {
      const std::string& t = c.texts.at(a);
      if (t.empty() || demian::backend::Trim(t) != t) std::abort();
      int n = demian::backend::CountSentences(t);
      if (n < 1 || n > max_sentences) std::abort();
    }
  }
  if (c.ok() != (c.errors.empty() && !c.empty)) std::abort();
}

void CheckAnnotation(const demian::Result<std::optional<std::string>>& a) {
  if (!a.ok() || !a->has_value()) return;
  const std::string& t = **a;
  if (t.empty() || t.size() > demian::serve::kMaxAnnotationChars) std::abort();
  if (demian::backend::CountSentences(t) > demian::serve::kMaxAnnotationSentences) std::abort();
  if (t.find_first_of("\n\r\t") != std::string::npos) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string_view input(reinterpret_cast<const char*>(data), size);
  static const std::vector<std::string> kOne{"physical_motion"};
  static const std::vector<std::string> kAll{"physical_motion", "scene_composition", "arm_pose", "reasoning"};
  int max_sentences = size > 0 ? 1 + data[0] % 3 : 2;

  auto completion = demian::backend::ParseCompletion(input);
  if (completion.ok()) {
    Check(demian::backend::ValidateContent(completion->content, kAll, max_sentences), kAll, max_sentences);
  }
  Check(demian::backend::ValidateContent(input, kOne, max_sentences), kOne, max_sentences);
  Check(demian::backend::ValidateContent(input, kAll, max_sentences), kAll, max_sentences);
  CheckAnnotation(demian::serve::ParseInstructorReply(input, "fuzz"));
  CheckAnnotation(demian::serve::ValidateAnnotation(input));
  (void)demian::backend::CountSentences(input);
  (void)demian::backend::StripFences(input);
  return 0;
}
