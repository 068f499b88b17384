// Tests of `demian view` (library and binary) and of the pages DeMiAn writes as a browser shows
// them: the view page and the report/frontier SVGs are loaded in headless Chromium (Debian's
// `chromium`, scripts/debian-packages.txt); those tests skip when /usr/bin/chromium is absent.
#include "view/view.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <map>
#include <regex>
#include <set>
#include <thread>

#include "store/store.h"
#include "testing/testing.h"
#include "video/frames.h"

namespace demian::view {
namespace {
namespace view_test {

namespace fs = std::filesystem;
using testing::RunDemian;

constexpr const char* kChromium = "/usr/bin/chromium";
constexpr const char* kHostile = "<script>document.title='pwned'</script><img src=x onerror=\"document.title='pwned'\">";

#define CHROMIUM_OR_SKIP() \
  if (::access(kChromium, X_OK) != 0) GTEST_SKIP() << kChromium << " not installed (Debian package chromium)"

// Headless Chromium on a file:// URL, with a fresh profile and no network services.
testing::RunResult Chromium(const std::string& url, const std::vector<std::string>& mode) {
  testing::TempDir profile("chromium-profile");
  std::vector<std::string> argv = {"timeout", "120", kChromium, "--headless", "--no-sandbox", "--disable-gpu",
                                   "--disable-quic", "--no-first-run", "--disable-background-networking",
                                   "--disable-component-update", "--disable-sync", "--hide-scrollbars",
                                   "--user-data-dir=" + profile.path().string(), "--virtual-time-budget=5000"};
  argv.insert(argv.end(), mode.begin(), mode.end());
  argv.push_back(url);
  return testing::Run(argv);
}

std::string DumpDom(const std::string& url) {
  auto r = Chromium(url, {"--dump-dom"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return r.out;
}

// The body of `dir`/index.html as its script left it, once per URL fragment of `hashes` (""
// for none), all in one browser run: a harness page beside the view opens each in an iframe
// (file:// pages may read each other only with --allow-file-access-from-files) and copies the
// frame's body into a marked <div>. One string per fragment; empty when the run failed.
std::vector<std::string> FramesDom(const fs::path& dir, const std::vector<std::string>& hashes) {
  testing::WriteFile(dir / "frames.html", R"(<!DOCTYPE html><html><body><script>
var hashes = )" + nlohmann::json(hashes).dump() + R"(, pending = hashes.length, boxes = [];
hashes.forEach(function (h, i) {
  var box = document.createElement('div');
  box.id = 'frame-' + i;
  boxes.push(document.body.appendChild(box));
});
hashes.forEach(function (h, i) {
  var f = document.createElement('iframe');
  f.addEventListener('load', function () {
    boxes[i].innerHTML = f.contentDocument.body.innerHTML;
    f.remove();
    if (--pending === 0) document.body.setAttribute('data-done', '1');
  });
  f.src = 'index.html' + (h ? '#' + h : '');
  document.body.appendChild(f);
});
</script></body></html>
)");
  auto r = Chromium("file://" + fs::absolute(dir / "frames.html").string(), {"--allow-file-access-from-files", "--dump-dom"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  if (r.exit_code != 0 || r.out.find("data-done=\"1\"") == std::string::npos) {
    ADD_FAILURE() << "not every frame loaded:\n" << r.out.substr(0, 2000);
    return {};
  }
  std::vector<std::string> out;
  for (size_t i = 0; i < hashes.size(); ++i) {
    size_t begin = r.out.find("<div id=\"frame-" + std::to_string(i) + "\">");
    size_t end = r.out.find("<div id=\"frame-" + std::to_string(i + 1) + "\">");
    if (begin == std::string::npos) return {};
    out.push_back(r.out.substr(begin, end == std::string::npos ? std::string::npos : end - begin));
  }
  return out;
}

// A screenshot of `url` as a decoded image (empty on failure).
Image Screenshot(const std::string& url, int width, int height) {
  testing::TempDir dir("shot");
  std::string png = dir / "shot.png";
  auto r = Chromium(url, {"--screenshot=" + png, "--window-size=" + std::to_string(width) + "," + std::to_string(height)});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  if (!fs::exists(png)) {
    ADD_FAILURE() << "no screenshot written for " << url << ": " << r.err;
    return {};
  }
  std::string bytes = testing::ReadFile(png);
  // DEMIAN_SCREENSHOT_DIR=DIR keeps every screenshot for a person to look at.
  if (const char* keep = std::getenv("DEMIAN_SCREENSHOT_DIR")) {
    static int n = 0;
    std::string name = fs::path(url.substr(0, url.find('#'))).filename().string();
    testing::WriteFile((fs::path(keep) / (std::to_string(n++) + "_" + name + ".png")).string(), bytes);
  }
  auto img = video::DecodePng(bytes.data(), bytes.size());
  EXPECT_TRUE(img.ok()) << img.status().ToString();
  return img.ok() ? *img : Image{};
}

struct PixelStats {
  double non_white = 0;  // fraction of pixels not near-white
  size_t colours = 0;    // distinct colours (quantised to 5 bits per channel)
  double stddev = 0;     // of luminance
};

PixelStats Stats(const Image& img) {
  PixelStats s;
  if (img.empty()) return s;
  std::set<int> colours;
  double sum = 0, sum2 = 0;
  size_t n = static_cast<size_t>(img.width) * img.height, non_white = 0;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* p = img.rgb.data() + 3 * i;
    if (p[0] < 235 || p[1] < 235 || p[2] < 235) ++non_white;
    colours.insert((p[0] >> 3) << 10 | (p[1] >> 3) << 5 | (p[2] >> 3));
    double y = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
    sum += y;
    sum2 += y * y;
  }
  s.non_white = static_cast<double>(non_white) / static_cast<double>(n);
  s.colours = colours.size();
  double mean = sum / static_cast<double>(n);
  s.stddev = std::sqrt(std::max(0.0, sum2 / static_cast<double>(n) - mean * mean));
  return s;
}

// Opening tags of the elements `tag` whose class attribute contains `cls`, from a DOM dump.
std::vector<std::string> Tags(const std::string& dom, const std::string& tag, const std::string& cls) {
  std::vector<std::string> out;
  std::regex re("<" + tag + "\\b[^>]*>");
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), re); it != std::sregex_iterator(); ++it) {
    std::string t = it->str();
    std::smatch m;
    if (std::regex_search(t, m, std::regex("class=\"([^\"]*)\"")) &&
        (" " + m[1].str() + " ").find(" " + cls + " ") != std::string::npos)
      out.push_back(t);
  }
  return out;
}

std::string Attr(const std::string& tag, const std::string& name) {
  std::smatch m;
  if (std::regex_search(tag, m, std::regex("\\s" + name + "=\"([^\"]*)\""))) return m[1].str();
  return "";
}

// Segment ids of the cards the page's script left visible.
std::set<std::string> VisibleCards(const std::string& dom) {
  std::set<std::string> out;
  for (const auto& t : Tags(dom, "article", "seg")) {
    bool visible = Attr(t, "data-visible") == "1";
    bool hidden = std::regex_search(t, std::regex("\\shidden(=|\\s|>)"));
    EXPECT_NE(visible, hidden) << "data-visible and hidden disagree: " << t;
    if (visible) out.insert(Attr(t, "data-segment"));
  }
  return out;
}

size_t Count(const std::string& text, const std::string& needle) {
  size_t n = 0;
  for (size_t p = text.find(needle); p != std::string::npos; p = text.find(needle, p + 1)) ++n;
  return n;
}

// A sample dataset annotated by the kinematic backend, then edited through the store API so it
// holds one failed annotation, one contradicted one, a hostile caption and a segment with no
// annotations (pending). Built once for the suite.
class ViewStore : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir("view");
    std::string error;
    ds_ = new std::string(demian::testing::SampleDataset({"--episodes", "3", "--size", "128x96"}, "ds", &error));
    ASSERT_FALSE(ds_->empty()) << error;
    auto a = RunDemian({"annotate", *ds_, "--store", *dir_ / "ann.duckdb", "--backend", "kinematic",
                        "--strategy", "gripper", "--quiet"});
    ASSERT_EQ(a.exit_code, 0) << a.err;

    auto st = store::Store::Open(*dir_ / "ann.duckdb");
    ASSERT_TRUE(st.ok()) << st.status().ToString();
    auto segs = st->Segments();
    auto anns = st->Annotations();
    ASSERT_TRUE(segs.ok() && anns.ok());
    ASSERT_GE(segs->size(), 3u);
    std::vector<store::AnnotationRow> edits;
    for (auto row : *anns) {
      if (row.segment_id == (*segs)[0].segment.id && row.aspect == "physical_motion") {
        row.status = "failed";
        row.text.clear();
        row.error = "HTTP 500 from <b>upstream</b> & retries exhausted";
        row.attempts = 3;
        edits.push_back(row);
      } else if (row.segment_id == (*segs)[1].segment.id && row.aspect == "arm_pose") {
        row.grounding = "contradicted";
        row.tokens_in = 1234;
        row.tokens_out = 56;
        edits.push_back(row);
      } else if (row.segment_id == (*segs)[2].segment.id && row.aspect == "reasoning") {
        row.text = kHostile;
        edits.push_back(row);
      }
    }
    ASSERT_EQ(edits.size(), 3u);
    ASSERT_TRUE(st->PutAnnotations(edits).ok());
    store::SegmentRow pending = (*segs)[0];
    pending.segment.id = "pendingseg000001";
    pending.segment.from = 0;
    pending.segment.to = 10;
    pending.segment.label = "a label with <b>markup</b>";
    ASSERT_TRUE(st->PutSegments({pending}).ok());
    failed_segment_ = new std::string((*segs)[0].segment.id);
    contradicted_segment_ = new std::string((*segs)[1].segment.id);
    dataset_id_ = new std::string((*segs)[0].dataset_id);
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete failed_segment_;
    delete contradicted_segment_;
    delete dataset_id_;
  }

  static std::string Store() { return *dir_ / "ann.duckdb"; }
  static std::string Dataset() { return *ds_; }

  // Segment ids matching a predicate on (segment, its annotations), from the store itself.
  static std::set<std::string> Expected(
      const std::function<bool(const store::SegmentRow&, const std::vector<store::AnnotationRow>&)>& pred) {
    auto st = store::Store::Open(Store());
    EXPECT_TRUE(st.ok());
    auto anns = st->Annotations();
    auto segs = st->Segments();
    EXPECT_TRUE(anns.ok() && segs.ok());
    std::map<std::string, std::vector<store::AnnotationRow>> by;
    for (const auto& a : *anns) by[a.segment_id].push_back(a);
    std::set<std::string> out;
    for (const auto& s : *segs)
      if (pred(s, by[s.segment.id])) out.insert(s.segment.id);
    return out;
  }

  static testing::TempDir* dir_;
  static std::string* ds_;  // the shared sample dataset (read-only)
  static std::string* failed_segment_;
  static std::string* contradicted_segment_;
  static std::string* dataset_id_;
};

testing::TempDir* ViewStore::dir_ = nullptr;
std::string* ViewStore::ds_ = nullptr;
std::string* ViewStore::failed_segment_ = nullptr;
std::string* ViewStore::contradicted_segment_ = nullptr;
std::string* ViewStore::dataset_id_ = nullptr;

TEST(HtmlEscape, EntitiesControlsAndBadUtf8) {
  EXPECT_EQ(HtmlEscape("<a href=\"x\">Tom & 'Jerry'</a>"),
            "&lt;a href=&quot;x&quot;&gt;Tom &amp; &#39;Jerry&#39;&lt;/a&gt;");
  EXPECT_EQ(HtmlEscape("line\nnext\ttab\x01\x7f"), "line\nnext\ttab  ");
  EXPECT_EQ(HtmlEscape("caf\xC3\xA9 \xE2\x86\x92 ok"), "caf\xC3\xA9 \xE2\x86\x92 ok");
  EXPECT_EQ(HtmlEscape("bad \xC3 \xFF \xC0\xAF end"), "bad \xEF\xBF\xBD \xEF\xBF\xBD \xEF\xBF\xBD\xEF\xBF\xBD end");
}

TEST_F(ViewStore, LoadViewStatesAndProblemsOnly) {
  ViewOptions o;
  o.store = Store();
  auto data = LoadView(o);
  ASSERT_TRUE(data.ok()) << data.status().ToString();
  std::map<std::string, std::map<std::string, std::string>> state;
  for (const auto& s : data->segments)
    for (const auto& a : s.aspects) state[s.segment.segment.id][a.aspect] = a.state;
  EXPECT_EQ(static_cast<int64_t>(data->segments.size()), data->segments_in_store);
  EXPECT_EQ(state[*failed_segment_]["physical_motion"], "failed");
  EXPECT_EQ(state[*contradicted_segment_]["arm_pose"], "contradicted");
  for (const auto& a : {"physical_motion", "scene_composition", "arm_pose", "reasoning"})
    EXPECT_EQ(state["pendingseg000001"][a], "pending") << a;

  o.problems_only = true;
  auto problems = LoadView(o);
  ASSERT_TRUE(problems.ok());
  std::set<std::string> ids;
  for (const auto& s : problems->segments) ids.insert(s.segment.segment.id);
  EXPECT_EQ(ids, (std::set<std::string>{*failed_segment_, *contradicted_segment_}));
  o.problems_only = false;
  o.limit = 1;
  auto one = LoadView(o);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->segments.size(), 1u);
  o.backend = "no-such-backend";
  o.limit = -1;
  auto none = LoadView(o);
  ASSERT_TRUE(none.ok());
  for (const auto& s : none->segments)
    for (const auto& a : s.aspects) EXPECT_EQ(a.state, "pending");
}

TEST(LoadView, VersionsOkFirstThenNewest) {
  testing::TempDir dir("versions");
  {
    auto st = store::Store::Open(dir / "s.duckdb");
    ASSERT_TRUE(st.ok());
    store::SegmentRow seg;
    seg.segment.id = "seg1";
    seg.segment.task = "t";
    seg.dataset_id = "d";
    ASSERT_TRUE(st->PutSegments({seg}).ok());
    auto row = [](const std::string& status, const std::string& text, const std::string& model) {
      store::AnnotationRow r;
      r.segment_id = "seg1";
      r.aspect = "reasoning";
      r.status = status;
      r.text = text;
      r.backend = "openai";
      r.model = model;
      r.prompt_hash = "h";
      if (status == "failed") r.error = "timeout";
      return r;
    };
    ASSERT_TRUE(st->PutAnnotations({row("ok", "the old good one", "m1")}).ok());
    ASSERT_TRUE(st->PutAnnotations({row("failed", "", "m2")}).ok());  // newer, but not ok
  }
  ViewOptions o;
  o.store = dir / "s.duckdb";
  auto data = LoadView(o);
  ASSERT_TRUE(data.ok()) << data.status().ToString();
  ASSERT_EQ(data->segments.size(), 1u);
  const AspectView& r = data->segments[0].aspects[3];
  EXPECT_EQ(r.aspect, "reasoning");
  EXPECT_EQ(r.state, "ok");
  EXPECT_EQ(r.row->text, "the old good one");
  EXPECT_EQ(r.other_versions, 1);
  o.model = "m2";
  auto m2 = LoadView(o);
  ASSERT_TRUE(m2.ok());
  EXPECT_EQ(m2->segments[0].aspects[3].state, "failed");
  EXPECT_EQ(m2->segments[0].aspects[3].other_versions, 0);
  std::string html = RenderHtml(*data, "abc");
  EXPECT_NE(html.find("+1 other version"), std::string::npos);
  EXPECT_NE(html.find("script-src 'nonce-abc'"), std::string::npos);
  EXPECT_NE(html.find("<script nonce=\"abc\">"), std::string::npos);
  // Among ok ones the newest wins (m9 sorts after m1, so only its time can choose it).
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  {
    auto st = store::Store::Open(dir / "s.duckdb");
    ASSERT_TRUE(st.ok());
    store::AnnotationRow newer;
    newer.segment_id = "seg1";
    newer.aspect = "reasoning";
    newer.status = "ok";
    newer.text = "the new good one";
    newer.backend = "openai";
    newer.model = "m9";
    newer.prompt_hash = "h";
    ASSERT_TRUE(st->PutAnnotations({newer}).ok());
  }
  o.model.clear();
  auto latest = LoadView(o);
  ASSERT_TRUE(latest.ok());
  EXPECT_EQ(latest->segments[0].aspects[3].row->text, "the new good one");
  EXPECT_EQ(latest->segments[0].aspects[3].other_versions, 2);
}

TEST_F(ViewStore, PageFilesAndEscaping) {
  testing::TempDir out("page");
  auto r = RunDemian({"view", Store(), "--out", out / "v", "--thumbs", "3", "--thumb-width", "96"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, out / "v/index.html\n");
  EXPECT_NE(r.err.find("1 failed, 1 contradicted, 4 pending"), std::string::npos) << r.err;
  std::string html = testing::ReadFile(out / "v/index.html");
  // Only the page's own script; the hostile caption and markup arrive as text.
  EXPECT_EQ(Count(html, "<script"), 1u);
  EXPECT_NE(html.find("&lt;script&gt;document.title=&#39;pwned&#39;&lt;/script&gt;&lt;img src=x onerror="),
            std::string::npos);
  EXPECT_NE(html.find("HTTP 500 from &lt;b&gt;upstream&lt;/b&gt; &amp; retries exhausted"), std::string::npos);
  EXPECT_NE(html.find("a label with &lt;b&gt;markup&lt;/b&gt;"), std::string::npos);
  EXPECT_EQ(html.find("http://"), std::string::npos) << "the page must not reference the network";
  EXPECT_EQ(html.find("https://"), std::string::npos);
  // Three thumbnails per segment, each a JPEG of the asked width.
  std::regex img_re("<img src=\"([^\"]+)\"");
  size_t imgs = 0;
  for (auto it = std::sregex_iterator(html.begin(), html.end(), img_re); it != std::sregex_iterator(); ++it, ++imgs) {
    std::string bytes = testing::ReadFile(out / ("v/" + (*it)[1].str()));
    auto jpeg = video::DecodeJpeg(bytes.data(), bytes.size());
    ASSERT_TRUE(jpeg.ok()) << (*it)[1].str() << ": " << jpeg.status().ToString();
    EXPECT_EQ(jpeg->width, 96);
    EXPECT_EQ(jpeg->height, 72);
  }
  auto segments = Expected([](auto&, auto&) { return true; });
  EXPECT_EQ(imgs, 3 * segments.size());
  // A second view into the same directory replaces the thumbnails, leaving no stale ones.
  auto again = RunDemian({"view", Store(), "--out", out / "v", "--thumbs", "1", "--limit", "2"});
  ASSERT_EQ(again.exit_code, 0) << again.err;
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(out / "v/thumbs")) files += e.path().extension() == ".jpg";
  EXPECT_EQ(files, 2u);
  EXPECT_NE(testing::ReadFile(out / "v/index.html").find("Listing the first 2 of"), std::string::npos);
}

TEST_F(ViewStore, DatasetMissingOrMoved) {
  testing::TempDir out("moved");
  // A store whose recorded dataset path no longer exists.
  std::string moved_store = out / "moved.duckdb";
  {
    auto src = store::Store::Open(Store());
    ASSERT_TRUE(src.ok());
    auto segs = *src->Segments();
    auto anns = *src->Annotations();
    for (auto& s : segs) s.dataset_root = out / "gone";
    auto dst = store::Store::Open(moved_store);
    ASSERT_TRUE(dst.ok());
    ASSERT_TRUE(dst->PutSegments(segs).ok());
    ASSERT_TRUE(dst->PutAnnotations(anns).ok());
  }
  auto r = RunDemian({"view", moved_store, "--out", out / "a"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::string html = testing::ReadFile(out / "a/index.html");
  EXPECT_EQ(Count(html, "<img"), 0u);
  EXPECT_NE(html.find("Thumbnails unavailable for dataset " + *dataset_id_), std::string::npos);
  EXPECT_NE(html.find("pass --dataset DIR if it moved"), std::string::npos);
  EXPECT_NE(r.err.find("note: Thumbnails unavailable"), std::string::npos) << r.err;
  EXPECT_EQ(Count(html, "<article class=\"seg"), Expected([](auto&, auto&) { return true; }).size());
  // --dataset points at where it went: the ids match, so thumbnails come back.
  auto d = RunDemian({"view", moved_store, "--dataset", Dataset(), "--out", out / "b", "--thumbs", "2"});
  ASSERT_EQ(d.exit_code, 0) << d.err;
  EXPECT_EQ(Count(testing::ReadFile(out / "b/index.html"), "<img"), 2 * Expected([](auto&, auto&) { return true; }).size());
  // --thumbs 0: no decoding at all, and the page says so.
  auto z = RunDemian({"view", moved_store, "--out", out / "c", "--thumbs", "0"});
  ASSERT_EQ(z.exit_code, 0) << z.err;
  EXPECT_NE(testing::ReadFile(out / "c/index.html").find("Thumbnails were not requested"), std::string::npos);
}

TEST(ViewCli, BadInput) {
  testing::TempDir dir("bad");
  auto missing = RunDemian({"view", dir / "nope.duckdb", "--out", dir / "o"});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("store not found: " + (dir / "nope.duckdb")), std::string::npos) << missing.err;
  EXPECT_FALSE(fs::exists(dir / "nope.duckdb")) << "view must not create a store";
  testing::WriteFile(dir / "text.duckdb", "this is not a database\n");
  auto text = RunDemian({"view", dir / "text.duckdb", "--out", dir / "o"});
  EXPECT_EQ(text.exit_code, 1);
  EXPECT_NE(text.err.find(dir / "text.duckdb"), std::string::npos) << text.err;
  testing::WriteFile(dir / "file", "x");
  {
    // While another process writes the store, view says so.
    auto writer = store::Store::Open(dir / "empty.duckdb");
    ASSERT_TRUE(writer.ok());
    auto locked = RunDemian({"view", dir / "empty.duckdb", "--out", dir / "o"});
    EXPECT_EQ(locked.exit_code, 1);
    EXPECT_NE(locked.err.find("locked by another process"), std::string::npos) << locked.err;
  }
  auto not_dir = RunDemian({"view", dir / "empty.duckdb", "--out", dir / "file"});
  EXPECT_EQ(not_dir.exit_code, 2);  // invalid argument
  EXPECT_NE(not_dir.err.find("exists and is not a directory"), std::string::npos) << not_dir.err;
  EXPECT_EQ(RunDemian({"view", dir / "empty.duckdb"}).exit_code, 2);
  EXPECT_EQ(RunDemian({"view", dir / "empty.duckdb", "--out", dir / "o", "--thumbs", "99"}).exit_code, 2);
}

// ---- in a browser ------------------------------------------------------------------------------

TEST_F(ViewStore, ChromiumRendersAndFilters) {
  CHROMIUM_OR_SKIP();
  testing::TempDir out("chromium");
  auto r = RunDemian({"view", Store(), "--out", out / "v", "--thumbs", "3"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string url = "file://" + fs::absolute(out / "v/index.html").string();
  auto all = Expected([](auto&, auto&) { return true; });

  std::string dom = DumpDom(url);
  ASSERT_NE(dom.find("data-shown="), std::string::npos) << "the page's script did not run:\n" << dom.substr(0, 2000);
  EXPECT_EQ(Tags(dom, "article", "seg").size(), all.size());
  EXPECT_EQ(VisibleCards(dom), all);
  EXPECT_NE(dom.find(std::to_string(all.size()) + " of " + std::to_string(all.size()) + " segments shown"),
            std::string::npos);
  // The hostile caption stayed text: the title is untouched and no <img src="x"> exists.
  EXPECT_NE(dom.find("<title>DeMiAn annotations — ann.duckdb</title>"), std::string::npos);
  EXPECT_EQ(dom.find("pwned</title>"), std::string::npos);
  EXPECT_EQ(dom.find("<img src=\"x\""), std::string::npos);
  EXPECT_NE(dom.find("&lt;script&gt;document.title='pwned'&lt;/script&gt;"), std::string::npos);
  // Every thumbnail the browser sees is a file beside the page.
  size_t seen = 0;
  std::regex img_re("<img src=\"([^\"]+)\"");
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), img_re); it != std::sregex_iterator(); ++it, ++seen)
    EXPECT_TRUE(fs::is_regular_file(out / ("v/" + (*it)[1].str()))) << (*it)[1].str();
  EXPECT_EQ(seen, 3 * all.size());

  // Expected visible cards of a filter, computed from the store with the page's rules: a card
  // shows when its task matches and some annotation of the chosen aspect has the chosen state.
  auto state_of = [](const store::AnnotationRow& a) {
    return a.status == "ok" && a.grounding == "contradicted" ? std::string("contradicted") : a.status;
  };
  auto expect = [&](const std::string& aspect, const std::string& want, const std::string& task) {
    return Expected([&](const store::SegmentRow& s, const std::vector<store::AnnotationRow>& anns) {
      if (!task.empty() && s.segment.task != task) return false;
      std::map<std::string, std::string> states;
      for (const auto& a : {"physical_motion", "scene_composition", "arm_pose", "reasoning"}) states[a] = "pending";
      for (const auto& a : anns) states[a.aspect] = state_of(a);
      for (const auto& [asp, st] : states) {
        if (!aspect.empty() && asp != aspect) continue;
        if (want.empty() || st == want || (want == "problem" && (st == "failed" || st == "contradicted"))) return true;
      }
      return false;
    });
  };
  std::string task;
  {
    auto st = store::Store::Open(Store());
    auto segs = st->Segments();
    ASSERT_TRUE(segs.ok());
    for (const auto& s : *segs)
      if (s.segment.id == *failed_segment_) task = s.segment.task;
  }
  std::string task_param;
  for (unsigned char c : task) {
    char buf[4];
    std::snprintf(buf, sizeof buf, "%%%02X", c);
    task_param += std::isalnum(c) ? std::string(1, static_cast<char>(c)) : std::string(buf);
  }
  // The fixture is what the cases below need to mean something.
  ASSERT_EQ(expect("", "failed", ""), (std::set<std::string>{*failed_segment_}));
  ASSERT_EQ(expect("", "problem", ""), (std::set<std::string>{*failed_segment_, *contradicted_segment_}));
  ASSERT_LT(expect("", "", task).size(), all.size());
  struct Case {
    std::string hash;
    std::set<std::string> want;
  };
  std::vector<Case> cases = {
      {"status=failed", expect("", "failed", "")},
      {"status=problem", expect("", "problem", "")},
      {"status=contradicted", expect("", "contradicted", "")},
      {"status=pending", expect("", "pending", "")},
      {"task=" + task_param, expect("", "", task)},
      {"aspect=arm_pose&status=contradicted", expect("arm_pose", "contradicted", "")},
      {"aspect=physical_motion&status=contradicted", {}},
      {"aspect=physical_motion&status=failed&task=" + task_param, expect("physical_motion", "failed", task)},
      {"aspect=reasoning&status=failed", {}},
  };
  // Every filter, and an aspect's rows (last), in one browser run.
  std::vector<std::string> hashes;
  for (const auto& c : cases) hashes.push_back(c.hash);
  hashes.push_back("aspect=reasoning");
  std::vector<std::string> frames = FramesDom(out / "v", hashes);
  ASSERT_EQ(frames.size(), hashes.size());
  for (size_t i = 0; i < cases.size(); ++i) {
    EXPECT_EQ(VisibleCards(frames[i]), cases[i].want) << cases[i].hash;
    EXPECT_EQ(Tags(frames[i], "article", "seg").size(), all.size()) << cases[i].hash;
  }
  // The controls: a harness page beside the view drives it in an iframe (file:// pages may read
  // each other only with --allow-file-access-from-files) and reports what the page did.
  testing::WriteFile(out / "v/harness.html", R"(<!DOCTYPE html><html><body>
<iframe id="f" src="index.html" width="1200" height="800"></iframe><pre id="out">not run</pre>
<script>
document.getElementById('f').addEventListener('load', function () {
  var w = this.contentWindow, d = this.contentDocument, out = [];
  function note(step) { out.push(step + ' ' + d.body.getAttribute('data-shown') + ' [' + w.location.hash + ']'); }
  d.getElementById('only-problems').click(); note('problems');
  var t = d.getElementById('f-task'); t.value = )" + nlohmann::json(task).dump() + R"(;
  t.dispatchEvent(new Event('change')); note('task');
  d.getElementById('reset').click(); note('reset');
  document.getElementById('out').textContent = out.join('|');
});
</script></body></html>
)");
  {
    auto run = Chromium("file://" + fs::absolute(out / "v/harness.html").string(),
                        {"--allow-file-access-from-files", "--dump-dom"});
    ASSERT_EQ(run.exit_code, 0) << run.err;
    std::smatch m;
    ASSERT_TRUE(std::regex_search(run.out, m, std::regex("<pre id=\"out\">([^<]*)</pre>"))) << run.out;
    std::string want_task = "#task=";
    for (char c : task) want_task += c == ' ' ? '+' : c;
    EXPECT_EQ(m[1].str(), "problems " + std::to_string(expect("", "problem", "").size()) + " [#status=problem]|task " +
                              std::to_string(expect("", "problem", task).size()) + " [" + want_task +
                              "&amp;status=problem]|reset " + std::to_string(all.size()) + " []");
  }

  // With an aspect chosen, only that aspect's rows stay visible.
  size_t rows_visible = 0;
  for (const auto& t : Tags(frames.back(), "section", "asp"))
    if (Attr(t, "data-visible") == "1") {
      ++rows_visible;
      EXPECT_EQ(Attr(t, "data-aspect"), "reasoning");
    }
  EXPECT_EQ(rows_visible, all.size());

  // A screenshot: a real picture (thumbnails, coloured badges), not a blank page.
  Image shot = Screenshot(url + "#status=problem", 1280, 2000);
  ASSERT_FALSE(shot.empty());
  EXPECT_EQ(shot.width, 1280);
  EXPECT_EQ(shot.height, 2000);
  PixelStats s = Stats(shot);
  EXPECT_GT(s.colours, 200u) << "too few colours for a page with video thumbnails";
  EXPECT_GT(s.stddev, 10.0);
  // The failed badge's red (#c53030) is on screen.
  size_t red = 0;
  for (size_t i = 0; i < shot.rgb.size(); i += 3)
    red += shot.rgb[i] > 180 && shot.rgb[i] < 215 && shot.rgb[i + 1] < 70 && shot.rgb[i + 2] < 70;
  EXPECT_GT(red, 100u);
}

TEST(ChromiumSvg, ReportAndFrontierPlotsRender) {
  CHROMIUM_OR_SKIP();
  testing::TempDir dir("svg");
  const std::string data = testing::SourceDir() + "/tests/data/results/";
  auto r = RunDemian({"report", data + "table1_robocasa.csv", "--suite", "robocasa", "--svg", dir / "plots"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto f = RunDemian({"frontier", data + "frontier_molmobot_like.csv", "--charge-annotation", "5e19", "--svg",
                      dir / "plots/frontier.svg"});
  ASSERT_EQ(f.exit_code, 0) << f.err;
  auto c = RunDemian({"report", data + "composite_aggregate.csv", "--suite", "composite", "--units", "percent", "--svg",
                      dir / "plots"});
  ASSERT_EQ(c.exit_code, 0) << c.err;
  std::vector<std::string> svgs;
  for (const auto& e : fs::directory_iterator(dir / "plots"))
    if (e.path().extension() == ".svg") svgs.push_back(e.path().string());
  std::sort(svgs.begin(), svgs.end());
  ASSERT_EQ(svgs.size(), 5u) << "heatmap_VLA, heatmap_WAM, averages, frontier, composite";
  // All plots in one browser run: a page stacks them at their own sizes (so a clipped or empty
  // part would show), one screenshot, cut into one region per plot.
  struct Plot {
    std::string path;
    int width, height, top;
  };
  std::vector<Plot> plots;
  int width = 0, height = 0;
  std::string page = "<!DOCTYPE html><html><body style=\"margin:0;background:#fff\">";
  for (const auto& svg : svgs) {
    std::string text = testing::ReadFile(svg);
    std::smatch m;
    ASSERT_TRUE(std::regex_search(text, m, std::regex("<svg[^>]*\\swidth=\"([0-9.]+)\"[^>]*\\sheight=\"([0-9.]+)\"")))
        << svg;
    Plot p{svg, static_cast<int>(std::ceil(std::stod(m[1].str()))), static_cast<int>(std::ceil(std::stod(m[2].str()))),
           height};
    page += "<img style=\"display:block\" src=\"file://" + svg + "\" width=\"" + std::to_string(p.width) +
            "\" height=\"" + std::to_string(p.height) + "\">";
    height += p.height;
    width = std::max(width, p.width);
    plots.push_back(p);
  }
  testing::WriteFile(dir / "plots.html", page + "</body></html>\n");
  Image shot = Screenshot("file://" + fs::absolute(dir / "plots.html").string(), width, height);
  ASSERT_FALSE(shot.empty());
  ASSERT_EQ(shot.width, width);
  ASSERT_EQ(shot.height, height);
  for (const auto& p : plots) {
    SCOPED_TRACE(p.path);
    Image img;
    img.width = p.width;
    img.height = p.height;
    for (int y = p.top; y < p.top + p.height; ++y) img.rgb.insert(img.rgb.end(), shot.pixel(0, y), shot.pixel(p.width, y));
    PixelStats s = Stats(img);
    EXPECT_GT(s.non_white, 0.005) << "blank plot";
    EXPECT_GT(s.colours, 8u) << "a plot draws its data in several colours";
    // The plots' data colours: heatmaps a deep blue shade, bar charts and curves the palette blue
    // (#4c72b0) — somewhere a clearly blue pixel.
    size_t blue = 0;
    for (size_t i = 0; i < img.rgb.size(); i += 3)
      blue += img.rgb[i + 2] > 120 && img.rgb[i + 2] > img.rgb[i] + 50 && img.rgb[i + 2] > img.rgb[i + 1] + 20;
    EXPECT_GT(blue, 200u) << "no data drawn in blue";
  }
}

}  // namespace view_test
}  // namespace
}  // namespace demian::view
