#include "results/attention.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>

#include <nlohmann/json.hpp>

#include "results/svg.h"

namespace demian::results {
namespace {

using Json = nlohmann::json;

bool IsPrompt(const std::string& kind) { return kind == "task" || kind == "annotation"; }

std::string Fmt(const char* format, double v) {
  char buf[48];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string PanelTitle(const AttentionPanel& p) {
  return p.label + " — " + p.condition + ", seed " + std::to_string(p.seed) + " episode " + std::to_string(p.episode) +
         ", step " + std::to_string(p.step) + (p.success ? " (success)" : " (failure)");
}

}  // namespace

double AttentionPanel::Share(const std::string& kind) const {
  double s = 0;
  for (size_t i = 0; i < tokens.size(); ++i)
    if (kinds[i] == kind) s += mean[i];
  return s;
}

Result<std::vector<AttentionPanel>> LoadAttention(const std::string& path, const std::string& label) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open");
  std::stringstream ss;
  ss << in.rdbuf();
  Json j = Json::parse(ss.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("episodes") || !j["episodes"].is_array())
    return Status::Corrupt(path + ": not an attention file of demian eval --attention-at (no \"episodes\" list)");
  std::string name = label;
  if (name.empty()) {
    name = std::filesystem::path(path).filename().string();
    for (const std::string suffix : {".attention.json", ".json"})
      if (name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
        name.resize(name.size() - suffix.size());
        break;
      }
  }
  std::vector<AttentionPanel> panels;
  try {
    for (const auto& e : j["episodes"]) {
      if (!e.contains("attention") || e["attention"].is_null()) continue;
      const Json& a = e["attention"];
      AttentionPanel p;
      p.label = name;
      p.task = e.at("task").get<std::string>();
      p.condition = e.at("condition").get<std::string>();
      p.prompt = e.value("prompt", std::string());
      p.seed = e.at("seed").get<int>();
      p.episode = e.at("episode").get<int>();
      p.step = e.value("step", 0);
      p.success = e.value("success", false);
      p.tokens = a.at("tokens").get<std::vector<std::string>>();
      p.kinds = a.at("kinds").get<std::vector<std::string>>();
      p.layers = a.at("layers").get<int>();
      p.heads = a.at("heads").get<int>();
      p.mean = a.at("mean").get<std::vector<double>>();
      for (const auto& layer : a.at("per_head"))
        for (const auto& head : layer)
          for (double v : head.get<std::vector<double>>()) p.per_head.push_back(v);
      const size_t n = p.tokens.size();
      if (p.kinds.size() != n || p.mean.size() != n ||
          p.per_head.size() != static_cast<size_t>(p.layers) * static_cast<size_t>(p.heads) * n)
        return Status::InvalidArgument(path + ": episode " + std::to_string(p.episode) + " of " + p.task +
                                       ": tokens, kinds, mean and per_head sizes disagree");
      panels.push_back(std::move(p));
    }
  } catch (const Json::exception& e) {
    return Status::Corrupt(path + ": " + e.what());
  }
  if (panels.empty()) return Status::InvalidArgument(path + ": no episode carries attention (did the policy answer \"demian/attention\"?)");
  return panels;
}

std::string AttentionSvg(const std::vector<AttentionPanel>& panels) {
  const double left = 60, right = 190, top = 40, plot_h = 150, label_h = 90, panel_gap = 40, bar_w = 22;
  size_t most = 1;
  double vmax = 0;
  for (const auto& p : panels) {
    size_t n = 0;
    for (size_t i = 0; i < p.tokens.size(); ++i)
      if (IsPrompt(p.kinds[i])) {
        ++n;
        vmax = std::max(vmax, p.mean[i]);
      }
    most = std::max(most, n);
  }
  vmax = std::max(0.01, std::ceil(vmax * 20.0 - 1e-9) / 20.0);  // a multiple of 0.05
  const double panel_h = 24 + plot_h + label_h;
  const double width = left + bar_w * static_cast<double>(most) + right;
  const double height = top + (panel_h + panel_gap) * static_cast<double>(panels.size());
  std::ostringstream out;
  const std::string title = "Action expert attention over the prompt's tokens";
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\""
      << Fmt("%.1f", width) << "\" height=\"" << Fmt("%.1f", height) << "\" viewBox=\"0 0 " << Fmt("%.1f", width) << " "
      << Fmt("%.1f", height) << "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">\n<title>"
      << XmlEscape(title) << "</title>\n<rect x=\"0\" y=\"0\" width=\"" << Fmt("%.1f", width) << "\" height=\""
      << Fmt("%.1f", height) << "\" fill=\"#ffffff\"/>\n";
  auto text = [&](double x, double y, const std::string& s, int size, const char* anchor, const std::string& extra = "") {
    out << "<text x=\"" << Fmt("%.1f", x) << "\" y=\"" << Fmt("%.1f", y) << "\" font-size=\"" << size
        << "\" text-anchor=\"" << anchor << "\" " << extra << ">" << XmlEscape(s) << "</text>\n";
  };
  text(10, 22, title + " (mean over layers, heads, action tokens and flow steps)", 14, "start", "font-weight=\"bold\"");
  for (size_t k = 0; k < panels.size(); ++k) {
    const AttentionPanel& p = panels[k];
    const double y0 = top + (panel_h + panel_gap) * static_cast<double>(k);
    const double y_base = y0 + 24 + plot_h;
    out << "<g class=\"panel\">\n";
    text(left, y0 + 12, PanelTitle(p), 12, "start", "font-weight=\"bold\"");
    const int ticks = static_cast<int>(std::lround(vmax / 0.05));
    for (int t = 0; t <= ticks; ++t) {
      double v = vmax * t / std::max(1, ticks), y = y_base - plot_h * v / vmax;
      out << "<line x1=\"" << Fmt("%.1f", left) << "\" y1=\"" << Fmt("%.1f", y) << "\" x2=\""
          << Fmt("%.1f", left + bar_w * static_cast<double>(most)) << "\" y2=\"" << Fmt("%.1f", y)
          << "\" stroke=\"#dddddd\"/>\n";
      text(left - 6, y + 4, Fmt("%.2f", v), 10, "end");
    }
    size_t col = 0;
    for (size_t i = 0; i < p.tokens.size(); ++i) {
      if (!IsPrompt(p.kinds[i])) continue;
      const double x = left + bar_w * static_cast<double>(col++), h = plot_h * std::min(p.mean[i], vmax) / vmax;
      const char* fill = p.kinds[i] == "annotation" ? "#dd8452" : "#4c72b0";
      out << "<rect class=\"bar " << p.kinds[i] << "\" x=\"" << Fmt("%.1f", x + 2) << "\" y=\"" << Fmt("%.1f", y_base - h)
          << "\" width=\"" << Fmt("%.1f", bar_w - 4) << "\" height=\"" << Fmt("%.1f", h) << "\" fill=\"" << fill
          << "\"><title>" << XmlEscape(p.tokens[i]) << ": " << Fmt("%.4f", p.mean[i]) << "</title></rect>\n";
      const double tx = x + bar_w / 2 + 4, ty = y_base + 8;
      text(tx, ty, p.tokens[i], 10, "end",
           "transform=\"rotate(-60 " + Fmt("%.1f", tx) + " " + Fmt("%.1f", ty) + ")\"");
    }
    out << "<line x1=\"" << Fmt("%.1f", left) << "\" y1=\"" << Fmt("%.1f", y_base) << "\" x2=\""
        << Fmt("%.1f", left + bar_w * static_cast<double>(most)) << "\" y2=\"" << Fmt("%.1f", y_base)
        << "\" stroke=\"#333333\"/>\n";
    const double lx = left + bar_w * static_cast<double>(most) + 16;
    double ly = y0 + 40;
    for (const char* kind : {"task", "annotation", "image", "state"}) {
      text(lx, ly, std::string(kind) + " tokens: " + Fmt("%.1f%%", 100 * p.Share(kind)), 11, "start");
      ly += 16;
    }
    out << "<rect x=\"" << Fmt("%.1f", lx) << "\" y=\"" << Fmt("%.1f", ly + 2) << "\" width=\"10\" height=\"10\" fill=\"#4c72b0\"/>\n";
    text(lx + 14, ly + 11, "task (<bos> + words)", 10, "start");
    out << "<rect x=\"" << Fmt("%.1f", lx) << "\" y=\"" << Fmt("%.1f", ly + 18) << "\" width=\"10\" height=\"10\" fill=\"#dd8452\"/>\n";
    text(lx + 14, ly + 27, "annotation", 10, "start");
    out << "</g>\n";
  }
  out << "</svg>\n";
  return out.str();
}

std::string AttentionMarkdown(const std::vector<AttentionPanel>& panels) {
  std::ostringstream out;
  out << "| Policy | Condition | Episode | Step | Outcome | task | annotation | image | state | Top prompt tokens |\n"
         "|---|---|---|---:|---|---:|---:|---:|---:|---|\n";
  for (const auto& p : panels) {
    std::vector<size_t> idx;
    for (size_t i = 0; i < p.tokens.size(); ++i)
      if (IsPrompt(p.kinds[i])) idx.push_back(i);
    std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return p.mean[a] > p.mean[b]; });
    std::string top;
    for (size_t k = 0; k < idx.size() && k < 8; ++k)
      top += (top.empty() ? "" : ", ") + std::string("`") + p.tokens[idx[k]] + "` " + Fmt("%.3f", p.mean[idx[k]]);
    out << "| " << p.label << " | " << p.condition << " | " << p.task << " s" << p.seed << " e" << p.episode << " | "
        << p.step << " | " << (p.success ? "success" : "failure") << " | " << Fmt("%.3f", p.Share("task")) << " | "
        << Fmt("%.3f", p.Share("annotation")) << " | " << Fmt("%.3f", p.Share("image")) << " | "
        << Fmt("%.3f", p.Share("state")) << " | " << top << " |\n";
  }
  out << "\nShares are of the attention the action tokens give the prefix (mean over layers, heads, action tokens and "
         "flow steps, normalised over the prefix tokens).\n";
  for (const auto& p : panels) out << "\n- " << p.label << " prompt: \"" << p.prompt << "\"";
  out << "\n";
  return out.str();
}

}  // namespace demian::results
