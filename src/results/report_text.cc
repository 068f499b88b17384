// report_text.cc — see report_text.h.
#include "results/report_text.h"

#include <cstdio>

#include "results/intervals.h"

namespace demian::results::text {

std::string Join(const std::vector<std::string>& v, const std::string& sep) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : sep) + s;
  return out;
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string LatexEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': case '%': case '$': case '#': case '_': case '{': case '}': out += '\\'; out += c; break;
      case '~': out += "\\textasciitilde{}"; break;
      case '^': out += "\\textasciicircum{}"; break;
      case '\\': out += "\\textbackslash{}"; break;
      default: out += c;
    }
  }
  return out;
}

std::string MdEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '|' || c == '*' || c == '_') out += '\\';
    out += c;
  }
  return out;
}

std::string Display(const std::optional<Ratio>& v) { return v ? FormatFixed(*v) : "—"; }
std::string DisplaySigned(const std::optional<Ratio>& v) { return v ? FormatSigned(*v) : "—"; }

std::string ArchLabel(const std::string& a) { return a.empty() ? "(all)" : a; }

std::string CountsCell(int64_t successes, int64_t trials) {
  auto [lo, hi] = WilsonInterval(successes, trials);
  char buf[96];
  std::snprintf(buf, sizeof buf, " %lld/%lld [%.2f, %.2f] |", static_cast<long long>(successes),
                static_cast<long long>(trials), lo, hi);
  return buf;
}

void AddCounts(nlohmann::json& cell, int64_t successes, int64_t trials) {
  auto [lo, hi] = WilsonInterval(successes, trials);
  cell["successes"] = successes;
  cell["trials"] = trials;
  cell["wilson95"] = {lo, hi};
}

std::string LegendLine(const std::vector<std::pair<std::string, std::string>>& named) {
  std::string out;
  for (const auto& [name, text] : named) out += std::string(out.empty() ? "" : "; ") + "`" + name + "` = " + MdEscape(text);
  return out.empty() ? out : "\nTasks: " + out + ".\n";
}

}  // namespace demian::results::text
