// reply.h — parsing and validating what an OpenAI-compatible server answers.
//
// Two layers, both pure functions over bytes (no curl, no I/O) so they build in the fuzz tree
// with nlohmann_json only:
//
//   ParseCompletion  the HTTP body of POST /chat/completions -> the assistant's content string,
//                    finish_reason and token usage. Fails with kCorrupt when the body is not the
//                    chat-completions shape ("not JSON: ...", "no choices[0].message").
//   ValidateContent  the assistant's content -> one validated text per requested aspect, or a
//                    precise reason per aspect that failed.
//
// The output contract (what we ask for in response_format and what we accept):
//   The content is a JSON object with one string field per requested aspect, named after the
//   aspect: {"physical_motion": "..."} in per-aspect mode, the four fields in joint mode. The
//   same shape in both modes keeps one validator and lets a reply say which aspect it answers.
//   Accepted leniently: surrounding whitespace, a Markdown fence (``` or ```json) around the
//   object, extra fields (ignored). Rejected: anything else that is not a JSON object, a missing
//   field, a non-string field, a field that is empty after trimming, more than max_sentences
//   sentences (CountSentences below).
//
// Empty content (whitespace only) is reported separately (ContentCheck::empty): it is what a
// thinking model produces when it spends max_tokens before answering (finish_reason "length"),
// and the caller retries it like a transport failure instead of asking for a correction.
//
// Thread-safety: free functions; safe to call concurrently.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace demian::backend {

// Token usage as the server reported it. nullopt = the field was absent (unknown, not zero):
// cached_tokens in particular is only present when the server is configured to report it.
struct Usage {
  std::optional<int64_t> prompt_tokens;
  std::optional<int64_t> completion_tokens;
  std::optional<int64_t> cached_tokens;  // usage.prompt_tokens_details.cached_tokens
};

struct Completion {
  std::string content;        // choices[0].message.content; text parts joined when it is an array
  std::string finish_reason;  // "" when absent
  std::string model;          // the model the server says answered; "" when absent
  Usage usage;
};

// Parses a chat-completions response body. content may be null/absent only when the server
// says why (e.g. finish_reason "length"): that yields an empty content, which ValidateContent
// reports as `empty`. Errors (kCorrupt): "not JSON: <parser message>", "not a JSON object",
// "no choices[0]", "no choices[0].message", "choices[0].message.content is a <type>".
Result<Completion> ParseCompletion(std::string_view body);

// The outcome of validating one reply against the requested aspects.
struct ContentCheck {
  bool empty = false;                          // whitespace-only content: retry, don't correct
  std::map<std::string, std::string> texts;    // aspect -> trimmed valid text
  std::map<std::string, std::string> errors;   // aspect -> why it is not valid
  // One user-facing sentence describing every problem, for the corrective retry message and
  // for the stored error, e.g. "3 sentences > 2 in 'arm_pose'" or "not JSON: ...".
  std::string reason;
  bool ok() const { return !empty && errors.empty(); }
};

// Validates the assistant's content. Every requested aspect ends up in exactly one of `texts`
// or `errors` (unless `empty`, in which case all are in errors with the same reason).
ContentCheck ValidateContent(std::string_view content, const std::vector<std::string>& aspects,
                             int max_sentences);

// Strips surrounding whitespace and one Markdown code fence (```lang ... ```), if present.
std::string_view StripFences(std::string_view content);

// Number of sentences in `text`. A sentence ends at '.', '!', '?' (or a run of them), optionally
// followed by closing quotes/brackets, then whitespace or the end of the text. Not a sentence end:
// a '.' inside a number ("0.5 m"), an ellipsis ("..." or U+2026), a known abbreviation ("e.g.",
// "i.e.", "approx.", "etc.", "vs.", "cf.", "ca.", "resp.", "incl.", "fig.", "mr.", "mrs.", "dr.";
// matched case-insensitively on the word before the '.'). So "... cups, etc. Then ..." counts
// as one sentence: the splitter errs towards accepting rather than rejecting a valid answer.
// Text after the last terminator counts as a sentence when it has a letter or digit. "" -> 0.
int CountSentences(std::string_view text);

// The whitespace-trimmed view of `s` (ASCII whitespace).
std::string_view Trim(std::string_view s);

}  // namespace demian::backend
