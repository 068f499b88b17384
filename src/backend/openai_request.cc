// openai_request.cc — see openai_request.h.
#include "backend/openai_request.h"

#include <algorithm>

namespace demian::backend {
namespace {

using nlohmann::json;

// {"physical_motion": "...", "arm_pose": "..."}: the shape shown to the model in plain text.
std::string ShapeText(const std::vector<std::string>& aspects) {
  std::string s = "{";
  for (size_t i = 0; i < aspects.size(); ++i) s += (i ? ", \"" : "\"") + aspects[i] + "\": \"...\"";
  return s + "}";
}

// Stands in for frame i's URL while the body is serialised. Control characters around it make a
// collision need a prompt text that is exactly this string; even then the splice below stays
// in bounds (a missing placeholder is an internal error, answered with the slow path).
std::string FramePlaceholder(size_t i) { return std::string("\x01") + "demian-frame-" + std::to_string(i) + "\x01"; }

}  // namespace

std::string JpegDataUrl(std::string_view jpeg) { return "data:image/jpeg;base64," + Base64Encode(jpeg); }

std::string FramesIntro(size_t frames) {
  return "The following " + std::to_string(frames) + (frames == 1 ? " frame is" : " frames are") +
         " sampled in temporal order from one clip.";
}

std::string InstructionText(const AnnotationRequest& request, const std::vector<std::string>& aspects) {
  std::string s;
  for (const auto& aspect : aspects) {
    auto it = request.instructions.find(aspect);
    std::string text = it != request.instructions.end() && !Trim(it->second).empty()
                           ? std::string(Trim(it->second))
                           : "Describe the " + AspectWords(aspect) + " in this clip.";
    if (aspects.size() > 1) s += aspect + ": ";
    s += text + "\n";
  }
  int n = request.max_sentences;
  s += "\nAnswer with only the JSON object " + ShapeText(aspects) + ", each value at most " +
       std::to_string(n) + (n == 1 ? " sentence." : " sentences.");
  return s;
}

ChatPrompt MakeChatPrompt(const AnnotationRequest& request,
                          std::shared_ptr<const std::vector<std::string>> image_urls) {
  ChatPrompt p;
  p.system_text = request.system_text;
  p.image_urls = image_urls ? std::move(image_urls) : std::make_shared<const std::vector<std::string>>();
  p.context_text = request.context_text;
  p.aspects = request.aspects;
  p.max_sentences = request.max_sentences;
  p.instruction = InstructionText(request, request.aspects);
  return p;
}

json ResponseFormat(const std::vector<std::string>& aspects) {
  json props = json::object();
  for (const auto& a : aspects) props[a] = {{"type", "string"}};
  json schema = {{"type", "object"},
                 {"properties", props},
                 {"required", aspects},
                 {"additionalProperties", false}};
  std::string name = aspects.size() == 1 ? "demian_" + aspects[0] : "demian_joint";
  return {{"type", "json_schema"}, {"json_schema", {{"name", name}, {"strict", true}, {"schema", schema}}}};
}

namespace {

// Serialises the body. With `splice`, frame URLs are stood in for by placeholders and spliced
// into the serialised text afterwards: a data URL needs no JSON escaping, and letting nlohmann
// copy and escape-scan ~100 KB per frame per call dominated the client's CPU. Returns "" when a
// placeholder is missing (cannot happen; the caller then serialises without splicing).
std::string Serialise(const ChatPrompt& prompt, const ChatOptions& options,
                      const std::vector<ChatCorrection>& corrections, bool splice) {
  static const std::vector<std::string> kNone;
  const auto& urls = prompt.image_urls ? *prompt.image_urls : kNone;
  json user = json::array();
  if (!urls.empty()) user.push_back({{"type", "text"}, {"text", FramesIntro(urls.size())}});
  for (size_t i = 0; i < urls.size(); ++i) {
    user.push_back({{"type", "image_url"}, {"image_url", {{"url", splice ? FramePlaceholder(i) : urls[i]}}}});
  }
  if (!prompt.context_text.empty()) user.push_back({{"type", "text"}, {"text", prompt.context_text}});
  user.push_back({{"type", "text"}, {"text", prompt.instruction}});

  json messages = json::array();
  if (!prompt.system_text.empty()) messages.push_back({{"role", "system"}, {"content", prompt.system_text}});
  messages.push_back({{"role", "user"}, {"content", std::move(user)}});
  for (const auto& c : corrections) {
    messages.push_back({{"role", "assistant"}, {"content", c.assistant}});
    messages.push_back({{"role", "user"}, {"content", c.user}});
  }
  json body = {{"model", options.model},
               {"messages", std::move(messages)},
               {"max_tokens", options.max_tokens},
               {"temperature", options.temperature},
               {"response_format", ResponseFormat(prompt.aspects)}};
  if (options.no_thinking) body["chat_template_kwargs"] = {{"enable_thinking", false}};
  // Invalid UTF-8 in a prompt file must not abort the run: replace it.
  std::string skeleton = body.dump(-1, ' ', false, json::error_handler_t::replace);
  if (!splice || urls.empty()) return skeleton;
  size_t total = skeleton.size();
  for (const auto& url : urls) total += url.size();
  std::string out;
  out.reserve(total);
  size_t pos = 0;
  for (size_t i = 0; i < urls.size(); ++i) {
    std::string placeholder = json(FramePlaceholder(i)).dump();  // as serialised, quotes included
    size_t at = skeleton.find(placeholder, pos);
    if (at == std::string::npos) return "";
    out.append(skeleton, pos, at - pos);
    out += '"';
    out += urls[i];
    out += '"';
    pos = at + placeholder.size();
  }
  out.append(skeleton, pos, std::string::npos);
  return out;
}

}  // namespace

std::string BuildChatBody(const ChatPrompt& prompt, const ChatOptions& options,
                          const std::vector<ChatCorrection>& corrections) {
  std::string body = Serialise(prompt, options, corrections, /*splice=*/true);
  return body.empty() ? Serialise(prompt, options, corrections, /*splice=*/false) : body;
}

std::string CorrectionText(const ContentCheck& check, const std::vector<std::string>& aspects,
                           int max_sentences) {
  return "Your answer was invalid (" + check.reason + "). Answer again with at most " +
         std::to_string(max_sentences) + (max_sentences == 1 ? " sentence" : " sentences") +
         " per field, as only the JSON object " + ShapeText(aspects) + ".";
}

}  // namespace demian::backend
