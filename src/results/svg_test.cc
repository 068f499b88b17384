#include "results/svg.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <cstring>

#include "testing/testing.h"

namespace demian::results {
namespace {
namespace svg_test {

std::string Data(const std::string& f) { return testing::SourceDir() + "/tests/data/results/" + f; }

// A strict enough well-formedness check: balanced tags, quoted attributes, known entities.
::testing::AssertionResult WellFormed(const std::string& xml) {
  std::vector<std::string> stack;
  size_t i = xml.find("<svg");
  if (i == std::string::npos) return ::testing::AssertionFailure() << "no <svg> root";
  while (i < xml.size()) {
    size_t lt = xml.find('<', i);
    std::string text = xml.substr(i, lt == std::string::npos ? std::string::npos : lt - i);
    for (size_t a = text.find('&'); a != std::string::npos; a = text.find('&', a + 1)) {
      bool known = false;
      for (const char* e : {"amp;", "lt;", "gt;", "quot;", "apos;"}) known |= text.compare(a + 1, std::strlen(e), e) == 0;
      if (!known) return ::testing::AssertionFailure() << "bad entity near: " << text.substr(a, 12);
    }
    if (lt == std::string::npos) break;
    size_t gt = xml.find('>', lt);
    if (gt == std::string::npos) return ::testing::AssertionFailure() << "unterminated tag";
    std::string tag = xml.substr(lt + 1, gt - lt - 1);
    if (tag.find('<') != std::string::npos) return ::testing::AssertionFailure() << "'<' inside a tag: " << tag;
    size_t quotes = std::count(tag.begin(), tag.end(), '"');
    if (quotes % 2) return ::testing::AssertionFailure() << "unbalanced quotes in <" << tag << ">";
    if (tag[0] == '/') {
      std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name)
        return ::testing::AssertionFailure() << "</" << name << "> closes " << (stack.empty() ? "nothing" : stack.back());
      stack.pop_back();
    } else if (tag.back() != '/') {
      stack.push_back(tag.substr(0, tag.find_first_of(" \n\t")));
    }
    i = gt + 1;
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "<" << stack.back() << "> never closed";
  return ::testing::AssertionSuccess();
}

// The system Python's XML parser as a second opinion, when there is one.
void ParsesWithPython(const std::string& path) {
  if (!std::filesystem::exists("/usr/bin/python3")) return;
  auto r = testing::Run({"/usr/bin/python3", "-c", "import sys, xml.dom.minidom; xml.dom.minidom.parse(sys.argv[1])", path});
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

Report PaperReport() {
  auto results = LoadResults(Data("table1_robocasa.csv"));
  EXPECT_TRUE(results.ok());
  auto suite = LoadSuite(testing::SourceDir() + "/suites/robocasa.json");
  EXPECT_TRUE(suite.ok());
  auto report = BuildReport(*results, *suite);
  EXPECT_TRUE(report.ok());
  return *report;
}

TEST(Svg, HeatmapIsWellFormedAndHoldsTheData) {
  Report report = PaperReport();
  std::string svg = HeatmapSvg(report, 0);
  EXPECT_TRUE(WellFormed(svg));
  for (const char* label : {"CloseBlenderLid", "TurnOnSinkFaucet", "Avg.", "Physical Motion", "w/ instructor",
                            "Per-task Best (oracle)", "VLA"})
    EXPECT_NE(svg.find(label), std::string::npos) << label;
  EXPECT_NE(svg.find(">.75<"), std::string::npos);  // SlideDishwasherRack, Physical Motion
  // One winner frame per underlined cell.
  size_t underlined = 0;
  for (const auto& r : report.blocks[0].rows)
    for (const auto& c : r.cells) underlined += c.underline;
  size_t frames = 0;
  for (size_t p = svg.find("class=\"winner\""); p != std::string::npos; p = svg.find("class=\"winner\"", p + 1)) ++frames;
  EXPECT_EQ(frames, underlined);
  testing::TempDir dir;
  testing::WriteFile(dir / "h.svg", svg);
  ParsesWithPython(dir / "h.svg");
}

// The root's width and height attributes.
std::pair<double, double> SvgSize(const std::string& svg) {
  auto attr = [&](const std::string& name) {
    size_t at = svg.find(" " + name + "=\"", svg.find("<svg"));
    return at == std::string::npos ? 0.0 : std::stod(svg.substr(at + name.size() + 3));
  };
  return {attr("width"), attr("height")};
}

std::string Unescape(std::string s) {
  for (auto [entity, c] : std::vector<std::pair<std::string, std::string>>{
           {"&lt;", "<"}, {"&gt;", ">"}, {"&quot;", "\""}, {"&apos;", "'"}, {"&amp;", "&"}})
    for (size_t at = s.find(entity); at != std::string::npos; at = s.find(entity, at + 1)) s.replace(at, entity.size(), c);
  return s;
}

// Every rotated column header of a heatmap lies inside the viewBox: a header set at (x, y) rotated
// by -60 degrees with estimated length L reaches up to y - L sin 60 - ascent cos 60 and right to
// x + L cos 60 + descent sin 60. Returns how many headers were checked.
size_t ExpectHeadersInside(const std::string& svg) {
  auto [width, height] = SvgSize(svg);
  EXPECT_GT(width, 0);
  EXPECT_GT(height, 0);
  size_t checked = 0;
  const std::string open = "<text class=\"column-header\" transform=\"translate(";
  for (size_t at = svg.find(open); at != std::string::npos; at = svg.find(open, at + 1)) {
    size_t p = at + open.size();
    double x = std::stod(svg.substr(p));
    double y = std::stod(svg.substr(svg.find(',', p) + 1));
    EXPECT_NE(svg.substr(p, svg.find('>', p) - p).find("rotate(-60)"), std::string::npos);
    size_t text_from = svg.find('>', p) + 1;
    std::string text = Unescape(svg.substr(text_from, svg.find("</text>", text_from) - text_from));
    const double font = 11, length = TextWidthEstimate(text, font);
    const double top = y - length * std::sin(M_PI / 3) - 0.8 * font * std::cos(M_PI / 3);
    const double right = x + length * std::cos(M_PI / 3) + 0.25 * font * std::sin(M_PI / 3);
    EXPECT_GE(top, 0) << "'" << text << "' leaves the top of the SVG";
    EXPECT_LE(right, width) << "'" << text << "' leaves the right of the SVG";
    EXPECT_GE(x - 0.8 * font, 0);
    ++checked;
  }
  return checked;
}

TEST(Svg, HeatmapHeadersFitInsideTheViewBox) {
  // Full-sentence task names without a legend (the default suite): the longest header, 56
  // characters (about 340 px high once rotated; the old layout capped the band at 150 px), must
  // still fit; under the sample suite the headers are the short names.
  const std::vector<std::string> tasks = {"pick up the blue cube and place it on the yellow pad",
                                          "open the drawer, press the button, then close the drawer", "open the drawer"};
  std::string csv = "task,condition,seed,episode,success\n";
  for (const auto& t : tasks)
    for (const char* c : {"baseline", "physical_motion", "w/ learned instructor"})
      for (int e = 0; e < 3; ++e) csv += "\"" + t + "\"," + c + ",0," + std::to_string(e) + "," + (e == 0 ? "1" : "0") + "\n";
  auto results = ParseResultsCsv(csv, "r.csv");
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  std::string svg = HeatmapSvg(*report, 0);
  EXPECT_TRUE(WellFormed(svg));
  EXPECT_EQ(ExpectHeadersInside(svg), 4u);  // three tasks and Avg.
  EXPECT_GT(SvgSize(svg).second, 56 * 6.0 * std::sin(M_PI / 3));  // tall enough for the sentence

  auto suite = LoadSuite(testing::SourceDir() + "/suites/sample.json");
  ASSERT_TRUE(suite.ok());
  auto named = BuildReport(*results, *suite);
  ASSERT_TRUE(named.ok());
  std::string short_svg = HeatmapSvg(*named, 0);
  EXPECT_EQ(ExpectHeadersInside(short_svg), 4u);
  EXPECT_NE(short_svg.find(">pick_blue_yellow</text>"), std::string::npos);
  EXPECT_NE(short_svg.find(">open_press_close</text>"), std::string::npos);
  EXPECT_EQ(short_svg.find(">pick up the blue cube"), std::string::npos);
  EXPECT_LT(SvgSize(short_svg).second, SvgSize(svg).second);
  // The paper's CamelCase names too.
  EXPECT_EQ(ExpectHeadersInside(HeatmapSvg(PaperReport(), 0)), PaperReport().columns.size());
}

TEST(Svg, AveragesBarChart) {
  Report report = PaperReport();
  std::string svg = AveragesSvg(report);
  EXPECT_TRUE(WellFormed(svg));
  size_t bars = 0;
  for (size_t p = svg.find("class=\"bar\""); p != std::string::npos; p = svg.find("class=\"bar\"", p + 1)) ++bars;
  EXPECT_EQ(bars, 2u * 7u);  // six rows + oracle, per architecture
  EXPECT_NE(svg.find("VLA w/ instructor: .49"), std::string::npos);
  EXPECT_NE(svg.find("WAM Per-task Best (oracle): .20"), std::string::npos);
  testing::TempDir dir;
  testing::WriteFile(dir / "a.svg", svg);
  ParsesWithPython(dir / "a.svg");
}

TEST(Svg, EscapesLabels) {
  auto results = ParseResultsCsv("task,condition,sr\n\"<T&1>\",baseline,0.5\n\"<T&1>\",reasoning,0.4\n", "r.csv");
  ASSERT_TRUE(results.ok());
  auto report = BuildReport(*results, DefaultSuite());
  ASSERT_TRUE(report.ok());
  std::string svg = HeatmapSvg(*report, 0);
  EXPECT_TRUE(WellFormed(svg));
  EXPECT_NE(svg.find("&lt;T&amp;1&gt;"), std::string::npos);
}

TEST(Svg, CompositeBars) {
  auto results = LoadResults(Data("composite_aggregate.csv"), LoadOptions{Units::kPercent});
  ASSERT_TRUE(results.ok()) << results.status().ToString();
  auto suite = LoadSuite("composite");
  ASSERT_TRUE(suite.ok()) << suite.status().ToString();
  auto report = BuildCompositeReport(*results, *suite);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  std::string svg = CompositeSvg(*report, 0);
  EXPECT_TRUE(WellFormed(svg));
  const CompositeBlock& b = report->blocks[0];
  size_t bars = 0, best = 0, bold = 0;
  for (size_t p = svg.find("class=\"bar\""); p != std::string::npos; p = svg.find("class=\"bar\"", p + 1)) ++bars;
  for (size_t p = svg.find("class=\"best\""); p != std::string::npos; p = svg.find("class=\"best\"", p + 1)) ++best;
  for (const auto& row : b.bold) bold += std::count(row.begin(), row.end(), true);
  EXPECT_EQ(bars, b.metrics.size() * b.configurations.size());
  EXPECT_EQ(best, bold);
  EXPECT_NE(svg.find("phase-1, ours-dynamic: .65"), std::string::npos);
  EXPECT_NE(svg.find("full-task, ours-dynamic-instructor: .18"), std::string::npos);
  for (const auto& c : b.configurations) EXPECT_NE(svg.find(">" + c + "<"), std::string::npos) << c;
  testing::TempDir dir;
  testing::WriteFile(dir / "c.svg", svg);
  ParsesWithPython(dir / "c.svg");
}

TEST(Svg, FrontierPlot) {
  auto curves = LoadCurves(Data("frontier_molmobot_like.csv"));
  ASSERT_TRUE(curves.ok());
  FrontierOptions o;
  o.annotation_flops = 5e19;
  auto r = ComputeFrontier(*curves, o);
  ASSERT_TRUE(r.ok());
  std::string svg = FrontierSvg(*r);
  EXPECT_TRUE(WellFormed(svg));
  EXPECT_NE(svg.find("class=\"curve-baseline\""), std::string::npos);
  EXPECT_NE(svg.find("class=\"curve-annotated\""), std::string::npos);
  EXPECT_NE(svg.find("class=\"match\""), std::string::npos);
  EXPECT_NE(svg.find("62% less compute"), std::string::npos);
  EXPECT_NE(svg.find(">1e20<"), std::string::npos);  // log-x decade label
  testing::TempDir dir;
  testing::WriteFile(dir / "f.svg", svg);
  ParsesWithPython(dir / "f.svg");
}

}  // namespace svg_test
}  // namespace
}  // namespace demian::results
