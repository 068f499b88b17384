// html_fuzz — libFuzzer target for view/html.h HtmlEscape, which stands between VLM captions
// (and every other store string) and the `demian view` page. Invariants checked on any bytes:
// no markup character survives, every '&' starts one of the five entities, the output is valid
// UTF-8 with no control characters but tab and newline, and unescaping gives the input back
// whenever the input was valid UTF-8 free of other control characters.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "view/html.h"

namespace {

// Independent of html.cc: decodes and checks each sequence against the Unicode ranges.
bool ValidUtf8(const std::string& s) {
  for (size_t i = 0; i < s.size();) {
    unsigned char c = static_cast<unsigned char>(s[i]);
    size_t n = c < 0x80 ? 1 : c >= 0xc0 && c < 0xe0 ? 2 : c >= 0xe0 && c < 0xf0 ? 3 : c >= 0xf0 && c < 0xf8 ? 4 : 0;
    if (n == 0 || i + n > s.size()) return false;
    uint32_t cp = n == 1 ? c : n == 2 ? (c & 0x1f) : n == 3 ? (c & 0x0f) : (c & 0x07);
    for (size_t k = 1; k < n; ++k) {
      unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xc0) != 0x80) return false;
      cp = cp << 6 | (d & 0x3f);
    }
    static const uint32_t kMin[] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return false;
    i += n;
  }
  return true;
}

std::string Unescape(const std::string& s) {
  static const struct { const char* entity; char c; } kEntities[] = {
      {"&amp;", '&'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&quot;", '"'}, {"&#39;", '\''}};
  std::string out;
  for (size_t i = 0; i < s.size();) {
    if (s[i] != '&') {
      out += s[i++];
      continue;
    }
    bool known = false;
    for (const auto& e : kEntities)
      if (s.compare(i, std::strlen(e.entity), e.entity) == 0) {
        out += e.c;
        i += std::strlen(e.entity);
        known = true;
        break;
      }
    if (!known) std::abort();  // a bare '&' escaped the escaper
  }
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string in(reinterpret_cast<const char*>(data), size);
  std::string out = demian::view::HtmlEscape(in);
  for (char c : out) {
    if (c == '<' || c == '>' || c == '"' || c == '\'') std::abort();
    unsigned char u = static_cast<unsigned char>(c);
    if ((u < 0x20 && c != '\t' && c != '\n') || u == 0x7f) std::abort();
  }
  if (!ValidUtf8(out)) std::abort();
  std::string back = Unescape(out);
  bool clean = ValidUtf8(in);
  for (char c : in) {
    unsigned char u = static_cast<unsigned char>(c);
    clean = clean && !((u < 0x20 && c != '\t' && c != '\n') || u == 0x7f);
  }
  if (clean && back != in) std::abort();
  return 0;
}
