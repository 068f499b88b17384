// reply.cc — see reply.h. Everything here handles bytes from a remote server: no exception may
// escape (nlohmann throws on malformed input and on type mismatches), and no input may make a
// loop super-linear.
#include "backend/reply.h"

#include <algorithm>
#include <array>
#include <cctype>

#include <nlohmann/json.hpp>

namespace demian::backend {
namespace {

using nlohmann::json;

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }

const char* TypeName(const json& j) { return j.type_name(); }

std::optional<int64_t> IntField(const json& obj, const char* key) {
  if (!obj.is_object()) return std::nullopt;
  auto it = obj.find(key);
  if (it == obj.end()) return std::nullopt;
  if (it->is_number_integer() || it->is_number_unsigned()) return it->get<int64_t>();
  if (it->is_number_float()) {
    double d = it->get<double>();
    if (d >= 0 && d < 9e15) return static_cast<int64_t>(d);
  }
  return std::nullopt;
}

// Shortens untrusted text quoted in an error so one bad reply cannot flood a log or a store.
std::string Excerpt(std::string_view s, size_t max = 80) {
  std::string out;
  for (char c : s.substr(0, max)) out += (c == '\n' || c == '\r') ? ' ' : c;
  if (s.size() > max) out += "...";
  return out;
}

constexpr std::array<std::string_view, 13> kAbbreviations = {
    "e.g", "i.e", "approx", "etc", "vs", "cf", "ca", "resp", "incl", "fig", "mr", "mrs", "dr"};

bool IsAbbreviation(std::string_view text, size_t dot) {
  // The word before the '.' at `dot`: letters and inner dots back to whitespace or punctuation.
  size_t b = dot;
  while (b > 0) {
    unsigned char c = static_cast<unsigned char>(text[b - 1]);
    if (std::isalpha(c) || c == '.') --b; else break;
  }
  std::string word;
  for (size_t i = b; i < dot; ++i) word += static_cast<char>(std::tolower(static_cast<unsigned char>(text[i])));
  return std::find(kAbbreviations.begin(), kAbbreviations.end(), word) != kAbbreviations.end();
}

bool IsClosing(char c) { return c == '"' || c == '\'' || c == ')' || c == ']' || c == '}'; }

}  // namespace

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

std::string_view StripFences(std::string_view content) {
  std::string_view s = Trim(content);
  if (s.size() < 6 || s.substr(0, 3) != "```") return s;
  // Opening fence: ``` plus an optional language tag up to the end of the line.
  size_t nl = s.find('\n');
  if (nl == std::string_view::npos) return s;
  std::string_view body = s.substr(nl + 1);
  body = Trim(body);
  if (body.size() >= 3 && body.substr(body.size() - 3) == "```") body.remove_suffix(3);
  return Trim(body);
}

int CountSentences(std::string_view text) {
  int count = 0;
  bool has_content = false;  // a letter or digit since the last sentence end
  const size_t n = text.size();
  size_t i = 0;
  while (i < n) {
    char c = text[i];
    unsigned char uc = static_cast<unsigned char>(c);
    // U+2026 HORIZONTAL ELLIPSIS (E2 80 A6): never a sentence end.
    if (uc == 0xE2 && i + 2 < n && static_cast<unsigned char>(text[i + 1]) == 0x80 &&
        static_cast<unsigned char>(text[i + 2]) == 0xA6) {
      i += 3;
      continue;
    }
    if (c == '.' || c == '!' || c == '?') {
      size_t run_start = i;
      size_t dots = 0;
      while (i < n && (text[i] == '.' || text[i] == '!' || text[i] == '?')) {
        if (text[i] == '.') ++dots;
        ++i;
      }
      size_t run_len = i - run_start;
      while (i < n && IsClosing(text[i])) ++i;
      bool at_boundary = (i == n) || IsSpace(text[i]);
      if (!at_boundary || !has_content) continue;  // "0.5", "file.txt", or a stray run
      bool ellipsis = dots >= 3 && dots == run_len;
      bool abbreviation = run_len == 1 && text[run_start] == '.' && IsAbbreviation(text, run_start);
      if (ellipsis || abbreviation) continue;
      ++count;
      has_content = false;
      continue;
    }
    if (std::isalnum(uc) || uc >= 0x80) has_content = true;
    ++i;
  }
  if (has_content) ++count;
  return count;
}

Result<Completion> ParseCompletion(std::string_view body) {
  json j;
  try {
    j = json::parse(body.begin(), body.end());
  } catch (const json::exception& e) {
    return Status::Corrupt(std::string("not JSON: ") + e.what() + " in body '" + Excerpt(body) + "'");
  }
  if (!j.is_object()) return Status::Corrupt(std::string("not a JSON object but a ") + TypeName(j));
  Completion out;
  if (auto u = j.find("usage"); u != j.end() && u->is_object()) {
    out.usage.prompt_tokens = IntField(*u, "prompt_tokens");
    out.usage.completion_tokens = IntField(*u, "completion_tokens");
    if (auto d = u->find("prompt_tokens_details"); d != u->end()) {
      out.usage.cached_tokens = IntField(*d, "cached_tokens");
    }
  }
  if (auto m = j.find("model"); m != j.end() && m->is_string()) out.model = m->get<std::string>();
  auto choices = j.find("choices");
  if (choices == j.end() || !choices->is_array() || choices->empty() || !(*choices)[0].is_object()) {
    // OpenAI-style error objects arrive with 200 from some proxies.
    if (auto e = j.find("error"); e != j.end()) {
      std::string msg = e->is_object() && e->contains("message") && (*e)["message"].is_string()
                            ? (*e)["message"].get<std::string>()
                            : e->dump();
      return Status::Corrupt("no choices[0]; server error: " + Excerpt(msg, 200));
    }
    return Status::Corrupt("no choices[0]");
  }
  const json& choice = (*choices)[0];
  if (auto f = choice.find("finish_reason"); f != choice.end() && f->is_string()) {
    out.finish_reason = f->get<std::string>();
  }
  auto msg = choice.find("message");
  if (msg == choice.end() || !msg->is_object()) return Status::Corrupt("no choices[0].message");
  auto content = msg->find("content");
  if (content == msg->end() || content->is_null()) return out;  // empty: ValidateContent says so
  if (content->is_string()) {
    out.content = content->get<std::string>();
  } else if (content->is_array()) {
    // Content as parts: [{"type":"text","text":"..."}, ...]; non-text parts are ignored.
    for (const json& part : *content) {
      if (part.is_string()) {
        out.content += part.get<std::string>();
      } else if (part.is_object()) {
        auto t = part.find("text");
        if (t != part.end() && t->is_string()) out.content += t->get<std::string>();
      }
    }
  } else {
    return Status::Corrupt(std::string("choices[0].message.content is a ") + TypeName(*content));
  }
  return out;
}

ContentCheck ValidateContent(std::string_view content, const std::vector<std::string>& aspects,
                             int max_sentences) {
  ContentCheck check;
  auto fail_all = [&](const std::string& reason) {
    check.reason = reason;
    check.texts.clear();
    for (const auto& a : aspects) check.errors[a] = reason;
  };
  std::string_view s = StripFences(content);
  if (s.empty()) {
    check.empty = true;
    fail_all("empty reply");
    return check;
  }
  json j = json::parse(s.begin(), s.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    fail_all("not JSON: '" + Excerpt(s) + "'");
    return check;
  }
  if (!j.is_object()) {
    fail_all(std::string("reply is a JSON ") + TypeName(j) + ", not an object");
    return check;
  }
  std::vector<std::string> problems;
  for (const auto& aspect : aspects) {
    std::string why;
    auto it = j.find(aspect);
    if (it == j.end()) {
      why = "reply has no '" + aspect + "' field";
    } else if (!it->is_string()) {
      why = "'" + aspect + "' is a " + TypeName(*it) + ", not a string";
    } else {
      const std::string& raw = it->get_ref<const std::string&>();
      std::string_view text = Trim(raw);
      int sentences = CountSentences(text);
      if (text.empty()) {
        why = "'" + aspect + "' is empty";
      } else if (sentences > max_sentences) {
        why = std::to_string(sentences) + " sentences > " + std::to_string(max_sentences) + " in '" + aspect + "'";
      } else if (sentences == 0) {
        why = "'" + aspect + "' has no words";
      } else {
        check.texts[aspect] = std::string(text);
        continue;
      }
    }
    check.errors[aspect] = why;
    problems.push_back(why);
  }
  for (size_t i = 0; i < problems.size(); ++i) check.reason += (i ? "; " : "") + problems[i];
  return check;
}

}  // namespace demian::backend
