#include "results/svg.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "common/text.h"

namespace demian::results {
namespace {

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

void Header(std::ostringstream& out, double width, double height, const std::string& title) {
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"" << Num(width) << "\" height=\""
      << Num(height) << "\" viewBox=\"0 0 " << Num(width) << " " << Num(height)
      << "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">\n"
      << "<title>" << XmlEscape(title) << "</title>\n"
      << "<rect x=\"0\" y=\"0\" width=\"" << Num(width) << "\" height=\"" << Num(height) << "\" fill=\"#ffffff\"/>\n";
}

void Text(std::ostringstream& out, double x, double y, const std::string& s, int size, const char* anchor = "start",
          const char* extra = "") {
  out << "<text x=\"" << Num(x) << "\" y=\"" << Num(y) << "\" font-size=\"" << size << "\" text-anchor=\"" << anchor
      << "\" " << extra << ">" << XmlEscape(s) << "</text>\n";
}

// White (t=0) to a deep blue (t=1).
std::string Shade(double t) {
  t = std::clamp(t, 0.0, 1.0);
  int r = static_cast<int>(std::lround(247 + (8 - 247) * t));
  int g = static_cast<int>(std::lround(251 + (69 - 251) * t));
  int b = static_cast<int>(std::lround(255 + (148 - 255) * t));
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", r, g, b);
  return buf;
}

std::string ColumnTitle(const SuiteColumn& c) {
  if (c.group.empty()) return c.header;
  return c.header.empty() ? c.group : c.group + " " + c.header;
}

constexpr int kHeaderFont = 11;
constexpr double kSin60 = 0.8660254037844386;

const char* kPalette[] = {"#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c"};

}  // namespace

double TextWidthEstimate(const std::string& text, double font_size) {
  // Advance widths of DejaVu Sans (the widest of the fonts the SVGs name) in em, rounded up:
  // capitals and m/w up to 0.87 em, other letters and digits up to 0.64, narrow marks 0.35.
  double em = 0;
  for (unsigned char c : text) {
    if ((c & 0xC0) == 0x80) continue;  // UTF-8 continuation byte: counted with its lead byte
    if (c >= 0x80) em += 1.0;
    else if (std::isupper(c) || c == 'm' || c == 'w' || c == '%' || c == '@') em += 0.87;
    else if (c == ' ' || c == '.' || c == ',' || c == ':' || c == ';' || c == '\'' || c == '|' || c == 'i' ||
             c == 'l' || c == 'j' || c == '!')
      em += 0.35;
    else em += 0.64;
  }
  return em * font_size;
}

std::string XmlEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default:
        // Control characters are not allowed in XML 1.0.
        if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n') out += ' ';
        else out += c;
    }
  }
  return out;
}

std::string HeatmapSvg(const Report& report, size_t block_index) {
  const ReportBlock& b = report.blocks.at(block_index);
  const auto& cols = report.columns;
  std::vector<const ReportRow*> rows;
  for (const auto& r : b.rows) rows.push_back(&r);
  rows.push_back(&b.oracle);

  const double cell_w = 46, cell_h = 26, pad = 20;
  double left = 170;
  for (const auto* r : rows) left = std::max(left, TextWidthEstimate(r->label, 12) + 18);
  // Column headers are rotated by -60 degrees about (x + 4, y0 - 6): a header of length L rises
  // L sin 60 (plus half its ascent) and leans L cos 60 to the right. The header band and the width
  // are made to hold the longest, so no header leaves the viewBox.
  double longest = 0, right = left + cell_w * static_cast<double>(cols.size()) + pad;
  for (size_t c = 0; c < cols.size(); ++c) {
    const double l = TextWidthEstimate(ColumnTitle(cols[c]), kHeaderFont);
    longest = std::max(longest, l);
    right = std::max(right, left + cell_w * (static_cast<double>(c) + 0.5) + 4 + l * 0.5 + kHeaderFont + pad / 2);
  }
  const double header_h = std::max(30.0, longest * kSin60 + kHeaderFont + 2);
  const double width = right;
  const double height = 40 + header_h + cell_h * static_cast<double>(rows.size()) + 60;
  std::ostringstream out;
  std::string title = "Success rate by task and condition" + (b.architecture.empty() ? "" : " — " + b.architecture);
  Header(out, width, height, title);
  Text(out, 10, 22, title, 15, "start", "font-weight=\"bold\"");
  const double y0 = 40 + header_h;

  for (size_t c = 0; c < cols.size(); ++c) {
    double x = left + cell_w * (static_cast<double>(c) + 0.5);
    out << "<text class=\"column-header\" transform=\"translate(" << Num(x + 4) << "," << Num(y0 - 6)
        << ") rotate(-60)\" font-size=\"" << kHeaderFont << "\">"
        << XmlEscape(ColumnTitle(cols[c])) << "</text>\n";
  }
  for (size_t c = 0; c < cols.size(); ++c) {
    // Column-relative colour among the condition rows.
    double lo = 1e9, hi = -1e9;
    for (const auto& r : b.rows)
      if (r.cells[c].value) {
        lo = std::min(lo, r.cells[c].value->ToDouble());
        hi = std::max(hi, r.cells[c].value->ToDouble());
      }
    for (size_t i = 0; i < rows.size(); ++i) {
      const ReportCell& cell = rows[i]->cells[c];
      double x = left + cell_w * static_cast<double>(c), y = y0 + cell_h * static_cast<double>(i);
      bool is_oracle = rows[i] == &b.oracle;
      std::string fill = "#eeeeee";
      double t = 0;
      if (cell.value && !is_oracle) {
        t = hi > lo ? (cell.value->ToDouble() - lo) / (hi - lo) : 0.5;
        fill = Shade(0.1 + 0.8 * t);
      } else if (cell.value) {
        fill = "#f4f4f4";
      }
      out << "<rect x=\"" << Num(x) << "\" y=\"" << Num(y) << "\" width=\"" << Num(cell_w) << "\" height=\""
          << Num(cell_h) << "\" fill=\"" << fill << "\" stroke=\"#ffffff\" stroke-width=\"1\"/>\n";
      std::string label = cell.value ? FormatFixed(*cell.value) : "—";
      std::string colour = (!is_oracle && t > 0.55) ? "#ffffff" : "#222222";
      Text(out, x + cell_w / 2, y + cell_h / 2 + 4, label, 11, "middle",
           ("fill=\"" + colour + "\"" + (cell.bold ? " font-weight=\"bold\"" : "")).c_str());
      if (cell.bold && !cell.underline) {
        out << "<rect class=\"best-incl-instructor\" x=\"" << Num(x + 2) << "\" y=\"" << Num(y + 2) << "\" width=\""
            << Num(cell_w - 4) << "\" height=\"" << Num(cell_h - 4)
            << "\" fill=\"none\" stroke=\"#e67e22\" stroke-width=\"2\" stroke-dasharray=\"4,2\"/>\n";
      }
      if (cell.underline) {
        out << "<rect class=\"winner\" x=\"" << Num(x + 1.5) << "\" y=\"" << Num(y + 1.5) << "\" width=\""
            << Num(cell_w - 3) << "\" height=\"" << Num(cell_h - 3)
            << "\" fill=\"none\" stroke=\"#000000\" stroke-width=\"2.5\"/>\n";
        out << "<path d=\"M" << Num(x + 3) << " " << Num(y + 3) << " l7 0 l-7 7 z\" fill=\"#000000\"/>\n";
      }
    }
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    double y = y0 + cell_h * (static_cast<double>(i) + 0.5) + 4;
    Text(out, left - 8, y, rows[i]->label, 12, "end", rows[i] == &b.oracle ? "font-style=\"italic\"" : "");
  }
  double ly = y0 + cell_h * static_cast<double>(rows.size()) + 22;
  out << "<rect x=\"10\" y=\"" << Num(ly - 11) << "\" width=\"14\" height=\"14\" fill=\"none\" stroke=\"#000\" stroke-width=\"2.5\"/>\n";
  Text(out, 30, ly, "per-task winner among the five training-time rows", 11);
  out << "<rect x=\"10\" y=\"" << Num(ly + 7) << "\" width=\"14\" height=\"14\" fill=\"none\" stroke=\"#e67e22\" stroke-width=\"2\" stroke-dasharray=\"4,2\"/>\n";
  Text(out, 30, ly + 18, "best including w/ instructor; colour is relative within each column", 11);
  out << "</svg>\n";
  return out.str();
}

std::string AveragesSvg(const Report& report) {
  // One bar per row (and the oracle) of each block, at the headline column.
  struct Bar {
    std::string label;
    double value;
    bool oracle;
  };
  std::vector<std::pair<std::string, std::vector<Bar>>> groups;
  std::string column;
  for (const auto& b : report.blocks) {
    int h = b.headline >= 0 ? b.headline : static_cast<int>(report.columns.size()) - 1;
    column = ColumnTitle(report.columns[h]);
    std::vector<Bar> bars;
    for (const auto& r : b.rows)
      if (r.cells[h].value) bars.push_back({r.label, r.cells[h].value->ToDouble(), false});
    if (b.oracle.cells[h].value) bars.push_back({b.oracle.label, b.oracle.cells[h].value->ToDouble(), true});
    groups.push_back({b.architecture.empty() ? "(all)" : b.architecture, bars});
  }
  double vmax = 0;
  size_t nbars = 0;
  for (const auto& g : groups) {
    nbars += g.second.size();
    for (const auto& bar : g.second) vmax = std::max(vmax, bar.value);
  }
  vmax = std::max(0.05, std::ceil(vmax * 10.0 + 1e-9) / 10.0);
  const double bar_w = 30, gap = 30, left = 60, top = 50, plot_h = 260, bottom = 150;
  const double width = left + bar_w * static_cast<double>(nbars) + gap * static_cast<double>(groups.size()) + 40;
  const double height = top + plot_h + bottom;
  std::ostringstream out;
  std::string title = "Mean success rate (" + column + ") per condition";
  Header(out, width, height, title);
  Text(out, 10, 22, title, 15, "start", "font-weight=\"bold\"");
  const double y_base = top + plot_h;
  for (int k = 0; k <= 5; ++k) {
    double v = vmax * k / 5.0;
    double y = y_base - plot_h * v / vmax;
    out << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(y) << "\" x2=\"" << Num(width - 20) << "\" y2=\"" << Num(y)
        << "\" stroke=\"#dddddd\"/>\n";
    char buf[16];
    std::snprintf(buf, sizeof buf, "%.2f", v);
    Text(out, left - 6, y + 4, buf, 10, "end");
  }
  double x = left + gap / 2;
  for (const auto& [name, bars] : groups) {
    double gx = x;
    for (size_t i = 0; i < bars.size(); ++i) {
      const Bar& bar = bars[i];
      double h = plot_h * bar.value / vmax;
      const char* colour = bar.oracle ? "#bbbbbb" : kPalette[i % (sizeof kPalette / sizeof *kPalette)];
      out << "<rect class=\"bar\" x=\"" << Num(x + 3) << "\" y=\"" << Num(y_base - h) << "\" width=\"" << Num(bar_w - 6)
          << "\" height=\"" << Num(h) << "\" fill=\"" << colour << "\"><title>" << XmlEscape(name + " " + bar.label)
          << ": " << FormatFixed(Ratio::FromDouble(bar.value)) << "</title></rect>\n";
      Text(out, x + bar_w / 2, y_base - h - 4, FormatFixed(Ratio::FromDouble(bar.value)), 10, "middle");
      out << "<text transform=\"translate(" << Num(x + bar_w / 2 + 3) << "," << Num(y_base + 10)
          << ") rotate(60)\" font-size=\"11\">" << XmlEscape(bar.label) << "</text>\n";
      x += bar_w;
    }
    Text(out, (gx + x) / 2, y_base + bottom - 12, name, 13, "middle", "font-weight=\"bold\"");
    x += gap;
  }
  out << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(y_base) << "\" x2=\"" << Num(width - 20) << "\" y2=\""
      << Num(y_base) << "\" stroke=\"#333333\"/>\n</svg>\n";
  return out.str();
}

std::string CompositeSvg(const CompositeReport& report, size_t block_index) {
  const CompositeBlock& b = report.blocks.at(block_index);
  const size_t nconf = b.configurations.size(), nmet = b.metrics.size();
  double vmax = 0;
  for (const auto& row : b.values)
    for (const auto& v : row)
      if (v) vmax = std::max(vmax, v->ToDouble());
  vmax = std::max(0.05, std::ceil(vmax * 10.0 + 1e-9) / 10.0);
  const double bar_w = 24, gap = 28, left = 60, top = 50, plot_h = 260, legend_w = 210;
  const double group_w = bar_w * static_cast<double>(std::max<size_t>(nconf, 1)) + gap;
  const double width = left + group_w * static_cast<double>(nmet) + legend_w;
  const double height = top + plot_h + 60;
  std::ostringstream out;
  std::string title = "Phase-k and full-task success per configuration" +
                      (b.architecture.empty() ? std::string() : " — " + b.architecture);
  Header(out, width, height, title);
  Text(out, 10, 22, title, 15, "start", "font-weight=\"bold\"");
  const double y_base = top + plot_h, x_end = left + group_w * static_cast<double>(nmet);
  // Grid lines every 0.1 (every 0.01 below 0.1), so tick labels stay round.
  const int ticks = static_cast<int>(std::lround(vmax * (vmax < 0.1 ? 100.0 : 10.0)));
  for (int k = 0; k <= ticks; ++k) {
    double v = vmax * k / ticks;
    double y = y_base - plot_h * v / vmax;
    out << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(y) << "\" x2=\"" << Num(x_end) << "\" y2=\"" << Num(y)
        << "\" stroke=\"#dddddd\"/>\n";
    char buf[16];
    std::snprintf(buf, sizeof buf, "%.2f", v);
    Text(out, left - 6, y + 4, buf, 10, "end");
  }
  for (size_t m = 0; m < nmet; ++m) {
    double gx = left + gap / 2 + group_w * static_cast<double>(m);
    for (size_t c = 0; c < nconf; ++c) {
      const auto& v = b.values[m][c];
      if (!v) continue;
      double x = gx + bar_w * static_cast<double>(c), h = plot_h * v->ToDouble() / vmax;
      out << "<rect class=\"bar\" x=\"" << Num(x + 2) << "\" y=\"" << Num(y_base - h) << "\" width=\""
          << Num(bar_w - 4) << "\" height=\"" << Num(h) << "\" fill=\"" << kPalette[c % (sizeof kPalette / sizeof *kPalette)]
          << "\"><title>" << XmlEscape(b.metrics[m] + ", " + b.configurations[c]) << ": " << FormatFixed(*v)
          << "</title></rect>\n";
      Text(out, x + bar_w / 2, y_base - h - 4, FormatFixed(*v), 9, "middle");
      if (b.bold[m][c])
        out << "<path class=\"best\" d=\"M" << Num(x + bar_w / 2 - 5) << " " << Num(y_base - h - 22) << " l10 0 l-5 8 z\" "
            << "fill=\"#000000\"/>\n";
    }
    Text(out, gx + bar_w * static_cast<double>(nconf) / 2, y_base + 20, b.metrics[m], 12, "middle",
         "font-weight=\"bold\"");
  }
  out << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(y_base) << "\" x2=\"" << Num(x_end) << "\" y2=\""
      << Num(y_base) << "\" stroke=\"#333333\"/>\n";
  for (size_t c = 0; c < nconf; ++c) {
    double ly = top + 10 + 20 * static_cast<double>(c);
    out << "<rect x=\"" << Num(x_end + 14) << "\" y=\"" << Num(ly - 10) << "\" width=\"12\" height=\"12\" fill=\""
        << kPalette[c % (sizeof kPalette / sizeof *kPalette)] << "\"/>\n";
    Text(out, x_end + 32, ly, b.configurations[c], 11);
  }
  double ly = top + 10 + 20 * static_cast<double>(nconf) + 10;
  out << "<path d=\"M" << Num(x_end + 15) << " " << Num(ly - 9) << " l10 0 l-5 8 z\" fill=\"#000000\"/>\n";
  Text(out, x_end + 32, ly, "best per metric", 11);
  out << "</svg>\n";
  return out.str();
}

std::string FrontierSvg(const FrontierResult& r) {
  const double width = 640, height = 420, left = 70, right = 30, top = 50, bottom = 60;
  double xmin = 1e300, xmax = 0, ymax = 0;
  for (const Curve* c : {&r.baseline, &r.annotated})
    for (const auto& p : c->points) {
      xmin = std::min(xmin, p.flops);
      xmax = std::max(xmax, p.flops);
      ymax = std::max(ymax, p.success);
    }
  double lx0 = std::floor(std::log10(xmin)), lx1 = std::ceil(std::log10(xmax));
  if (lx1 <= lx0) lx1 = lx0 + 1;
  double ytop = std::max(0.1, std::ceil(ymax * 10.0 + 1e-9) / 10.0);
  const double pw = width - left - right, ph = height - top - bottom;
  auto X = [&](double flops) { return left + pw * (std::log10(flops) - lx0) / (lx1 - lx0); };
  auto Y = [&](double s) { return top + ph * (1.0 - s / ytop); };
  std::ostringstream out;
  std::string title = "Success vs total compute (annotation FLOPs charged)";
  Header(out, width, height, title);
  Text(out, 10, 22, title, 15, "start", "font-weight=\"bold\"");
  for (double e = lx0; e <= lx1 + 1e-9; e += 1) {
    double x = X(std::pow(10.0, e));
    out << "<line x1=\"" << Num(x) << "\" y1=\"" << Num(top) << "\" x2=\"" << Num(x) << "\" y2=\"" << Num(top + ph)
        << "\" stroke=\"#dddddd\"/>\n";
    Text(out, x, top + ph + 18, "1e" + std::to_string(static_cast<int>(e)), 11, "middle");
  }
  for (int k = 0; k <= 5; ++k) {
    double v = ytop * k / 5.0, y = Y(v);
    out << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(y) << "\" x2=\"" << Num(left + pw) << "\" y2=\"" << Num(y)
        << "\" stroke=\"#eeeeee\"/>\n";
    char buf[16];
    std::snprintf(buf, sizeof buf, "%.2f", v);
    Text(out, left - 6, y + 4, buf, 10, "end");
  }
  Text(out, left + pw / 2, height - 14, "total FLOPs (training + annotation), log scale", 12, "middle");
  out << "<text transform=\"translate(18," << Num(top + ph / 2) << ") rotate(-90)\" font-size=\"12\" text-anchor=\"middle\">success rate</text>\n";
  auto polyline = [&](const Curve& c, const char* colour, const std::string& cls) {
    out << "<polyline class=\"" << cls << "\" fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"2\" points=\"";
    for (const auto& p : c.points) out << Num(X(p.flops)) << "," << Num(Y(p.success)) << " ";
    out << "\"/>\n";
    for (const auto& p : c.points)
      out << "<circle cx=\"" << Num(X(p.flops)) << "\" cy=\"" << Num(Y(p.success)) << "\" r=\"3.5\" fill=\"" << colour
          << "\"><title>" << XmlEscape(c.condition) << ": " << Sci(p.flops) << " FLOPs, " << Num(100 * p.success)
          << "%</title></circle>\n";
  };
  polyline(r.baseline, "#4c72b0", "curve-baseline");
  polyline(r.annotated, "#dd8452", "curve-annotated");
  double yb = Y(r.baseline_best);
  out << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(yb) << "\" x2=\"" << Num(left + pw) << "\" y2=\"" << Num(yb)
      << "\" stroke=\"#4c72b0\" stroke-dasharray=\"5,4\"/>\n";
  if (r.matched) {
    double xm = X(r.match_flops), xb = X(r.baseline_best_flops);
    out << "<line class=\"match\" x1=\"" << Num(xm) << "\" y1=\"" << Num(yb) << "\" x2=\"" << Num(xm) << "\" y2=\""
        << Num(top + ph) << "\" stroke=\"#dd8452\" stroke-dasharray=\"3,3\"/>\n";
    out << "<line x1=\"" << Num(xm) << "\" y1=\"" << Num(yb - 12) << "\" x2=\"" << Num(xb) << "\" y2=\"" << Num(yb - 12)
        << "\" stroke=\"#333333\" stroke-width=\"1.5\"/>\n";
    char buf[96];
    std::snprintf(buf, sizeof buf, "%.0f%% less compute (%.1e FLOPs)", r.saving_percent, r.saving_flops);
    if (r.saving_flops < 0) std::snprintf(buf, sizeof buf, "%.0f%% more compute", -r.saving_percent);
    Text(out, (xm + xb) / 2, yb - 18, buf, 11, "middle");
  }
  out << "<rect x=\"" << Num(left + 12) << "\" y=\"" << Num(top + 8) << "\" width=\"14\" height=\"4\" fill=\"#4c72b0\"/>\n";
  Text(out, left + 32, top + 14, r.baseline.condition, 11);
  out << "<rect x=\"" << Num(left + 12) << "\" y=\"" << Num(top + 24) << "\" width=\"14\" height=\"4\" fill=\"#dd8452\"/>\n";
  Text(out, left + 32, top + 30, r.annotated.condition + " (+" + Sci(r.annotation_flops) + " annotation FLOPs)", 11);
  out << "</svg>\n";
  return out.str();
}

}  // namespace demian::results
