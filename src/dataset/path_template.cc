// path_template.cc — see path_template.h.
#include "dataset/path_template.h"

namespace demian::dataset {

Result<std::string> FormatPathTemplate(std::string_view tmpl, const TemplateVars& vars) {
  std::string out;
  auto bad = [&](const std::string& why) {
    return Status::InvalidArgument("path template '" + std::string(tmpl) + "': " + why);
  };
  for (size_t i = 0; i < tmpl.size(); ++i) {
    char c = tmpl[i];
    if (c == '}') {
      if (i + 1 < tmpl.size() && tmpl[i + 1] == '}') {
        out += '}';
        ++i;
        continue;
      }
      return bad("unmatched '}'");
    }
    if (c != '{') {
      out += c;
      continue;
    }
    if (i + 1 < tmpl.size() && tmpl[i + 1] == '{') {
      out += '{';
      ++i;
      continue;
    }
    size_t close = tmpl.find('}', i);
    if (close == std::string_view::npos) return bad("unmatched '{'");
    std::string_view field = tmpl.substr(i + 1, close - i - 1);
    std::string_view name = field, spec;
    if (size_t colon = field.find(':'); colon != std::string_view::npos) {
      name = field.substr(0, colon);
      spec = field.substr(colon + 1);
    }
    auto it = vars.find(name);
    if (it == vars.end()) return bad("unknown field '" + std::string(name) + "'");
    if (const auto* s = std::get_if<std::string>(&it->second)) {
      if (!spec.empty()) return bad("format spec on text field '" + std::string(name) + "'");
      out += *s;
    } else {
      int64_t v = std::get<int64_t>(it->second);
      size_t width = 0;
      bool zero = false;
      if (!spec.empty()) {
        if (spec.back() != 'd') return bad("unsupported format spec '" + std::string(spec) + "'");
        std::string_view digits = spec.substr(0, spec.size() - 1);
        if (!digits.empty() && digits[0] == '0') {
          zero = true;
          digits.remove_prefix(1);
        }
        for (char d : digits) {
          if (d < '0' || d > '9' || width > 64) return bad("unsupported format spec '" + std::string(spec) + "'");
          width = width * 10 + static_cast<size_t>(d - '0');
        }
      }
      std::string num = std::to_string(v < 0 ? -v : v);
      std::string sign = v < 0 ? "-" : "";
      if (num.size() + sign.size() < width)
        num = (zero ? sign + std::string(width - num.size() - sign.size(), '0') + num
                    : std::string(width - num.size() - sign.size(), ' ') + sign + num);
      else
        num = sign + num;
      out += num;
    }
    i = close;
  }
  return out;
}

std::string StandardChunkTemplate(std::string_view tmpl) {
  std::string out;
  size_t i = 0;
  while (i < tmpl.size()) {
    size_t at = tmpl.find("chunk-{", i);
    if (at == std::string_view::npos) break;
    size_t close = tmpl.find('}', at);
    if (close == std::string_view::npos) break;
    out.append(tmpl.substr(i, at - i));
    out += "chunk-{episode_chunk:03d}";
    i = close + 1;
  }
  out.append(tmpl.substr(i));
  return out;
}

}  // namespace demian::dataset
