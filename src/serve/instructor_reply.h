// instructor_reply.h — what the proxy accepts from an instructor: one short annotation or none.
//
// Pure functions over bytes (no curl, no threads), so the reply fuzz target builds them with
// backend/reply.cc alone. The chat-completions body is parsed by backend::ParseCompletion and
// sentences are counted by backend::CountSentences, the same functions the annotator uses, so a
// caption `demian annotate` stored as valid is never refused by `demian serve` for its length.
//
// Thread-safety: free functions; safe to call concurrently.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "common/status.h"

namespace demian::serve {

// The most an annotation may hold: sentences (backend::CountSentences) and characters.
inline constexpr int kMaxAnnotationSentences = 2;
inline constexpr size_t kMaxAnnotationChars = 600;

// Validates what an instructor produced: trims whitespace, strips one pair of surrounding
// quotes, folds newlines and tabs to spaces; empty -> nullopt (abstain). Errors: kCorrupt when
// the text has more than kMaxAnnotationSentences sentences or more than kMaxAnnotationChars
// characters.
Result<std::optional<std::string>> ValidateAnnotation(std::string_view text);

// The annotation in a chat-completions response body (the `openai` instructor): the assistant's
// content (backend::ParseCompletion), without a leading "<think>...</think>" block, unwrapped
// from {"annotation"|"text"|"instruction": "..."} when a model trained on JSON targets answers
// so, then ValidateAnnotation. Errors: kCorrupt for a body that is not a chat completion or an
// annotation that is not valid; the message is prefixed with `where`.
Result<std::optional<std::string>> ParseInstructorReply(std::string_view body, const std::string& where);

}  // namespace demian::serve
