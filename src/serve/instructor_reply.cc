// instructor_reply.cc — see instructor_reply.h. Handles bytes from a remote server: no exception
// may escape (nlohmann is used in its non-throwing form only).
#include "serve/instructor_reply.h"

#include <nlohmann/json.hpp>

#include "backend/reply.h"

namespace demian::serve {

namespace {

// Strips a leading "<think>...</think>" block some reasoning models emit in the content.
std::string StripThinking(std::string text) {
  auto end = text.find("</think>");
  if (text.rfind("<think>", 0) == 0 && end != std::string::npos) text.erase(0, end + 8);
  return text;
}

}  // namespace

Result<std::optional<std::string>> ValidateAnnotation(std::string_view raw) {
  std::string_view view = backend::Trim(raw);
  if (view.size() >= 2 &&
      ((view.front() == '"' && view.back() == '"') || (view.front() == '\'' && view.back() == '\''))) {
    view = backend::Trim(view.substr(1, view.size() - 2));
  }
  std::string text(view);
  if (text.empty()) return std::optional<std::string>();
  if (text.size() > kMaxAnnotationChars) {
    return Status::Corrupt("annotation has " + std::to_string(text.size()) + " characters; at most " +
                           std::to_string(kMaxAnnotationChars) + " allowed");
  }
  int sentences = backend::CountSentences(text);
  if (sentences > kMaxAnnotationSentences) {
    return Status::Corrupt("annotation has " + std::to_string(sentences) + " sentences; at most two allowed");
  }
  // One line: the prompt slot is a single string the policy tokenizes as is.
  for (char& c : text) {
    if (c == '\n' || c == '\r' || c == '\t') c = ' ';
  }
  return std::optional<std::string>(std::move(text));
}

Result<std::optional<std::string>> ParseInstructorReply(std::string_view body, const std::string& where) {
  auto completion = backend::ParseCompletion(body);
  if (!completion.ok()) return Status::Corrupt(where + ": unexpected reply: " + completion.status().message());
  std::string text = StripThinking(std::move(completion->content));
  // A model trained on JSON targets may answer {"annotation": "..."}.
  nlohmann::json inner = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (inner.is_object()) {
    for (const char* key : {"annotation", "text", "instruction"}) {
      auto it = inner.find(key);
      if (it != inner.end() && it->is_string()) {
        text = it->get<std::string>();
        break;
      }
    }
  }
  auto valid = ValidateAnnotation(text);
  if (!valid.ok()) return valid.status().WithContext(where);
  return valid;
}

}  // namespace demian::serve
