// openai_request.h — the bytes the openai backend sends: OpenAI chat-completions bodies.
//
// Layout of one request (SPEC §6), chosen so that prefix-caching servers (vLLM, SGLang) reuse
// the image prefix across the four aspect calls of a segment:
//
//   messages[0]  {"role":"system","content": system_text}
//   messages[1]  {"role":"user","content":[
//                  {"type":"text","text": intro},                  -- "The following N frames..."
//                  {"type":"image_url","image_url":{"url":"data:image/jpeg;base64,..."}}, ...
//                  {"type":"text","text": context_text},           -- omitted when empty
//                  {"type":"text","text": instruction}]}           -- aspect-specific, LAST
//   then, after a reply that failed validation (one corrective round):
//   messages[2]  {"role":"assistant","content": <the previous reply>}
//   messages[3]  {"role":"user","content": "Your answer was invalid (...). Answer again ..."}
//
// Everything before the instruction depends only on the segment (system text, frames, context),
// never on the aspect, so the serialised bytes up to the instruction are identical across the
// aspect calls of one segment (openai_test checks this).
//
// response_format is {"type":"json_schema","json_schema":{"name":"demian_<aspect>" (or
// "demian_joint"),"strict":true,"schema":{object with one required string field per aspect,
// additionalProperties false}}}. See reply.h for what is accepted back.
//
// Thread-safety: free functions over values.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "backend/backend.h"
#include "backend/reply.h"
#include "common/base64.h"

namespace demian::backend {

// Request-wide knobs that are not part of the prompt.
struct ChatOptions {
  std::string model;
  int max_tokens = 256;
  double temperature = 0.2;
  bool no_thinking = false;  // sends "chat_template_kwargs": {"enable_thinking": false}
};

// The prompt of one call, with frames already turned into data URLs (shared across the aspect
// calls of a segment: base64 is done once per segment, not once per call).
struct ChatPrompt {
  std::string system_text;
  std::shared_ptr<const std::vector<std::string>> image_urls;  // "data:image/jpeg;base64,..."
  std::string context_text;
  std::string instruction;            // aspect instruction(s) + the expected JSON shape
  std::vector<std::string> aspects;   // the fields the reply must have
  int max_sentences = 2;
};

// A corrective round: the assistant's invalid reply and the user's correction.
struct ChatCorrection {
  std::string assistant;
  std::string user;
};

// "data:image/jpeg;base64,<base64 of jpeg>" (common/base64.h does the Base64).
std::string JpegDataUrl(std::string_view jpeg);

// The instruction part for `aspects`: each aspect's instruction from the request (a generic one
// when the request has none), then the JSON shape and the sentence bound.
std::string InstructionText(const AnnotationRequest& request, const std::vector<std::string>& aspects);

// Builds the prompt for `request` (all of request.aspects in one call).
ChatPrompt MakeChatPrompt(const AnnotationRequest& request,
                          std::shared_ptr<const std::vector<std::string>> image_urls);

// The text part that introduces the frames; depends only on the frame count.
std::string FramesIntro(size_t frames);

nlohmann::json ResponseFormat(const std::vector<std::string>& aspects);

// The serialised JSON body of POST <base>/chat/completions.
std::string BuildChatBody(const ChatPrompt& prompt, const ChatOptions& options,
                          const std::vector<ChatCorrection>& corrections);

// The user message of the corrective round, e.g. "Your answer was invalid (3 sentences > 2 in
// 'arm_pose'). Answer again with at most 2 sentences per field, as only the JSON object
// {"arm_pose": "..."}."
std::string CorrectionText(const ContentCheck& check, const std::vector<std::string>& aspects,
                           int max_sentences);

}  // namespace demian::backend
