#include "view/view.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <sstream>

#include "common/aspects.h"
#include "common/file.h"
#include "dataset/dataset.h"
#include "store/store.h"
#include "video/frames.h"
#include "view/assets.h"

namespace demian::view {

namespace fs = std::filesystem;

namespace {

const std::vector<std::string>& States() {
  static const std::vector<std::string> k = {"ok", "contradicted", "failed", "abstained", "unavailable", "pending"};
  return k;
}

bool IsProblem(const std::string& state) { return state == "failed" || state == "contradicted"; }

std::string Fixed(double v, const char* fmt) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

std::string FileSafe(const std::string& s) {
  std::string out;
  for (char c : s) out += std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' ? c : '_';
  return out.empty() ? "_" : out;
}

std::string Nonce() {
  static const char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
  std::random_device rd;
  std::string out;
  for (int i = 0; i < 22; ++i) out += kAlphabet[rd() % (sizeof kAlphabet - 1)];
  return out;
}

// Decodes the thumbnails of every listed segment, one forward pass per episode, and writes them
// under out/thumbs. Never fails the page: problems become notes.
void WriteThumbnails(const ViewOptions& o, const fs::path& out, ViewData& data, int64_t* written) {
  if (o.thumbs <= 0) {
    data.notes.push_back("Thumbnails were not requested (--thumbs 0).");
    for (auto& s : data.segments) s.thumbs_note = "thumbnails not requested";
    return;
  }
  // The --dataset override, opened once.
  std::unique_ptr<dataset::Dataset> override_ds;
  std::string override_error;
  if (!o.dataset.empty()) {
    auto ds = dataset::Dataset::Open(o.dataset);
    if (ds.ok()) override_ds = std::move(ds).value();
    else override_error = ds.status().ToString();
  }
  struct Opened {
    std::unique_ptr<dataset::Dataset> ds;  // null when it could not be opened
    std::string error;
  };
  std::map<std::string, Opened> by_root;
  bool override_used = false;

  // Group segments by (dataset to read, episode), keeping page order inside each group.
  std::map<std::pair<const dataset::Dataset*, int64_t>, std::vector<SegmentView*>> groups;
  std::set<std::string> page_notes;
  for (auto& sv : data.segments) {
    const auto& row = sv.segment;
    const dataset::Dataset* ds = nullptr;
    if (override_ds && override_ds->id() == row.dataset_id) {
      ds = override_ds.get();
      override_used = true;
    } else {
      const std::string& root = row.dataset_root;
      auto it = by_root.find(root);
      if (it == by_root.end()) {
        Opened opened;
        if (root.empty()) {
          opened.error = "the store records no dataset path for it";
        } else {
          auto r = dataset::Dataset::Open(root);
          if (!r.ok()) opened.error = r.status().ToString();
          else if ((*r)->id() != row.dataset_id)
            opened.error = root + " now holds a different dataset (id " + (*r)->id() + ", the store's is " +
                           row.dataset_id + ")";
          else opened.ds = std::move(r).value();
        }
        it = by_root.emplace(root, std::move(opened)).first;
      }
      ds = it->second.ds.get();
      if (!ds) {
        std::string why = it->second.error;
        if (!o.dataset.empty())
          why += override_error.empty() ? "; --dataset " + o.dataset + " is a different dataset (id " +
                                              override_ds->id() + ")"
                                        : "; --dataset: " + override_error;
        sv.thumbs_note = "thumbnails unavailable: " + why;
        page_notes.insert("Thumbnails unavailable for dataset " + row.dataset_id + ": " + why +
                          (o.dataset.empty() ? " (pass --dataset DIR if it moved)" : ""));
        continue;
      }
    }
    groups[{ds, row.segment.episode}].push_back(&sv);
  }
  if (override_ds && !override_used)
    page_notes.insert("--dataset " + o.dataset + " (id " + override_ds->id() + ") matches no listed segment");
  if (!override_error.empty())
    page_notes.insert("--dataset cannot be opened (" + override_error + "); the recorded dataset paths were used");

  std::error_code ec;
  fs::path dir = out / "thumbs";
  fs::create_directories(dir, ec);
  if (ec) {
    page_notes.insert("Thumbnails unavailable: cannot create " + dir.string() + ": " + ec.message());
    for (auto& s : data.segments) s.thumbs_note = "thumbnails unavailable: cannot create the thumbs directory";
    groups.clear();
  }

  for (auto& [key, segs] : groups) {
    const dataset::Dataset* ds = key.first;
    const int64_t episode = key.second;
    auto fail = [&](const std::string& why) {
      for (auto* s : segs) s->thumbs_note = "thumbnails unavailable: " + why;
      page_notes.insert("Some thumbnails are unavailable (see the cards): " + why);
    };
    std::string camera = o.camera;
    if (camera.empty()) {
      for (const auto& c : ds->info().cameras)
        if (c.present) { camera = c.key; break; }
      if (camera.empty()) { fail(ds->info().root + " has no camera files"); continue; }
    }
    auto src = ds->Video(episode, camera);
    if (!src.ok()) { fail(src.status().ToString()); continue; }
    std::vector<std::vector<int64_t>> wanted;
    for (auto* s : segs) {
      int64_t from = std::clamp<int64_t>(s->segment.segment.from, 0, src->frames);
      int64_t to = std::clamp<int64_t>(s->segment.segment.to, from, src->frames);
      wanted.push_back(video::UniformIndices(from, to, o.thumbs));
    }
    video::SampleOptions so;
    so.width = o.thumb_width;
    auto images = video::SampleEpisode(*src, wanted, so);
    if (!images.ok()) { fail(images.status().ToString()); continue; }
    for (size_t i = 0; i < segs.size(); ++i) {
      SegmentView* s = segs[i];
      if (wanted[i].empty()) { s->thumbs_note = "empty frame span"; continue; }
      for (size_t k = 0; k < (*images)[i].size(); ++k) {
        const Image& img = (*images)[i][k];
        auto jpeg = video::EncodeJpeg(img, 80);
        std::string name = FileSafe(s->segment.segment.id) + "_" + std::to_string(k) + ".jpg";
        Status w = jpeg.ok() ? WriteFileAtomically(dir / name, *jpeg) : jpeg.status();
        if (!w.ok()) {
          s->thumbs_note = "thumbnail " + std::to_string(k) + " unavailable: " + w.ToString();
          page_notes.insert("Some thumbnails could not be written: " + w.ToString());
          break;
        }
        s->thumbs.push_back({"thumbs/" + name, wanted[i][k], img.width, img.height});
        ++*written;
      }
    }
  }
  for (const auto& n : page_notes) data.notes.push_back(n);
}

}  // namespace

Result<ViewData> LoadView(const ViewOptions& o) {
  if (o.thumbs < 0 || o.thumbs > 16) return Status::InvalidArgument("--thumbs must be between 0 and 16");
  if (o.thumb_width < 16 || o.thumb_width > 1024)
    return Status::InvalidArgument("--thumb-width must be between 16 and 1024");
  if (o.limit < -1) return Status::InvalidArgument("--limit must be at least 0");
  DEMIAN_ASSIGN_OR_RETURN(auto st, store::Store::OpenReadOnly(o.store));

  ViewData data;
  data.store_path = o.store;
  DEMIAN_ASSIGN_OR_RETURN(auto segs, st.Segments());
  data.segments_in_store = static_cast<int64_t>(segs.size());
  DEMIAN_ASSIGN_OR_RETURN(auto anns, st.LatestAnnotations({o.backend, o.model}));

  std::map<std::string, std::map<std::string, AspectView>> by_segment;
  std::set<std::string> extra_aspects;
  const auto& known = AllAspects();  // the page lists any other aspect found after them
  for (auto& latest : anns) {
    store::AnnotationRow& a = latest.row;
    AspectView v;
    v.aspect = a.aspect;
    v.state = a.status == "ok" && a.grounding == "contradicted" ? "contradicted" : a.status;
    v.other_versions = latest.versions - 1;
    if (std::find(known.begin(), known.end(), a.aspect) == known.end()) extra_aspects.insert(a.aspect);
    v.row = std::move(a);
    by_segment[v.row->segment_id][v.aspect] = std::move(v);
  }
  std::vector<std::string> aspects = known;
  aspects.insert(aspects.end(), extra_aspects.begin(), extra_aspects.end());

  int64_t skipped_ok = 0;
  for (auto& seg : segs) {
    SegmentView sv;
    sv.segment = std::move(seg);
    const auto& s = sv.segment.segment;
    auto found = by_segment.find(s.id);
    bool problem = false;
    for (const auto& a : aspects) {
      AspectView v;
      if (found != by_segment.end() && found->second.count(a)) {
        v = found->second[a];
      } else {
        v.aspect = a;
        v.state = "pending";
      }
      problem = problem || IsProblem(v.state);
      sv.aspects.push_back(std::move(v));
    }
    if (o.problems_only && !problem) {
      ++skipped_ok;
      continue;
    }
    if (o.limit >= 0 && static_cast<int64_t>(data.segments.size()) >= o.limit) continue;
    data.segments.push_back(std::move(sv));
  }
  if (o.problems_only)
    data.notes.push_back("Only segments with a failed or contradicted annotation are listed (--problems); " +
                         std::to_string(skipped_ok) + " others left out.");
  int64_t eligible = data.segments_in_store - (o.problems_only ? skipped_ok : 0);
  if (o.limit >= 0 && eligible > o.limit)
    data.notes.push_back("Listing the first " + std::to_string(o.limit) + " of " + std::to_string(eligible) +
                         " segments (--limit).");
  if (!o.backend.empty() || !o.model.empty())
    data.notes.push_back("Annotations restricted to" + (o.backend.empty() ? "" : " backend " + o.backend) +
                         (o.model.empty() ? "" : " model " + o.model) + ".");
  return data;
}

namespace {

// What the header shows: counts per state, the filter options.
struct PageSummary {
  std::map<std::string, int64_t> state_counts;
  std::set<std::string> tasks;
  std::vector<std::string> aspects;
  int64_t problem_segments = 0;
};

PageSummary Summarise(const ViewData& data) {
  PageSummary sum;
  auto& [state_counts, tasks, aspects, problem_segments] = sum;
  for (const auto& s : data.segments) {
    tasks.insert(s.segment.segment.task);
    bool problem = false;
    for (const auto& a : s.aspects) {
      state_counts[a.state]++;
      problem = problem || IsProblem(a.state);
      if (std::find(aspects.begin(), aspects.end(), a.aspect) == aspects.end()) aspects.push_back(a.aspect);
    }
    problem_segments += problem ? 1 : 0;
  }
  if (aspects.empty()) aspects = AllAspects();
  return sum;
}

// --- RenderHtml: the header (summary, notes, filters) ---------------------------------------

void RenderHeader(std::ostringstream& h, const ViewData& data, const PageSummary& sum) {
  auto E = HtmlEscape;
  const auto& [state_counts, tasks, aspects, problem_segments] = sum;
  h << "<header>\n<h1>Annotations of <code>" << E(data.store_path) << "</code></h1>\n";
  h << "<p class=\"summary\" id=\"summary\">" << data.segments.size() << " segments listed";
  if (static_cast<int64_t>(data.segments.size()) != data.segments_in_store)
    h << " (of " << data.segments_in_store << " in the store)";
  h << "; annotations:";
  for (const auto& st : States()) {
    auto n = state_counts.find(st);
    h << " <span class=\"count-" << st << "\">" << st << " " << (n == state_counts.end() ? 0 : n->second) << "</span>";
  }
  h << "</p>\n";
  for (const auto& n : data.notes) h << "<p class=\"note\">" << E(n) << "</p>\n";
  h << "<form id=\"filters\" autocomplete=\"off\">\n<label>Task <select id=\"f-task\"><option value=\"\">all tasks</option>";
  for (const auto& t : tasks) h << "<option value=\"" << E(t) << "\">" << E(t.empty() ? "(no task)" : t) << "</option>";
  h << "</select></label>\n<label>Aspect <select id=\"f-aspect\"><option value=\"\">all aspects</option>";
  for (const auto& a : aspects) h << "<option value=\"" << E(a) << "\">" << E(a) << "</option>";
  h << "</select></label>\n<label>Status <select id=\"f-status\"><option value=\"\">any</option>"
    << "<option value=\"problem\">failed or contradicted</option>";
  for (const auto& st : States()) h << "<option value=\"" << st << "\">" << st << "</option>";
  h << "</select></label>\n<button type=\"button\" id=\"only-problems\">Only failed / contradicted (" << problem_segments
    << ")</button>\n<button type=\"button\" id=\"reset\">Show all</button>\n<span id=\"shown\"></span>\n</form>\n</header>\n";
}

// --- RenderHtml: one aspect row of a card ---------------------------------------------------

void RenderAspect(std::ostringstream& h, const AspectView& a) {
  auto E = HtmlEscape;
  h << "<section class=\"asp state-" << E(a.state) << "\" data-aspect=\"" << E(a.aspect) << "\" data-state=\""
    << E(a.state) << "\" data-visible=\"1\">\n<h3>" << E(a.aspect) << " <span class=\"badge\">" << E(a.state)
    << "</span>";
  if (a.row && !a.row->grounding.empty())
    h << "<span class=\"grounding\">grounding: " << E(a.row->grounding) << "</span>";
  h << "</h3>\n";
  if (!a.row) {
    h << "<p class=\"empty\">not annotated yet</p>\n";
  } else {
    const auto& r = *a.row;
    if (r.status == "ok" || r.status == "abstained") {
      if (r.text.empty()) h << "<p class=\"empty\">(empty)</p>\n";
      else h << "<p class=\"caption\">" << E(r.text) << "</p>\n";
    }
    // Only a failure's message is an error; an unavailable/abstained aspect's is a reason.
    const char* cls = r.status == "failed" ? "error" : "reason";
    if (!r.error.empty()) h << "<p class=\"" << cls << "\">" << E(r.error) << "</p>\n";
    else if (r.status != "ok" && r.status != "abstained") h << "<p class=\"error\">no error recorded</p>\n";
    h << "<p class=\"stats\">tokens <span class=\"tokens-in\">" << r.tokens_in << "</span> in / <span "
      << "class=\"tokens-out\">" << r.tokens_out << "</span> out / "
      << (r.tokens_cached ? std::to_string(*r.tokens_cached) : std::string("?")) << " cached · " << r.attempts
      << (r.attempts == 1 ? " attempt" : " attempts") << " · " << Fixed(r.latency_ms, "%.0f") << " ms · "
      << E(r.backend) << (r.model.empty() ? "" : " / " + E(r.model));
    if (a.other_versions > 0)
      h << " · +" << a.other_versions << (a.other_versions == 1 ? " other version" : " other versions");
    h << "</p>\n";
  }
  h << "</section>\n";
}

// --- RenderHtml: one segment card -----------------------------------------------------------

void RenderCard(std::ostringstream& h, const SegmentView& sv) {
  auto E = HtmlEscape;
  const auto& row = sv.segment;
  const auto& s = row.segment;
  std::set<std::string> states;
  bool problem = false;
  for (const auto& a : sv.aspects) {
    states.insert(a.state);
    problem = problem || IsProblem(a.state);
  }
  std::string states_attr;
  for (const auto& st : states) states_attr += (states_attr.empty() ? "" : " ") + st;
  h << "<article class=\"seg" << (problem ? " problem" : "") << "\" id=\"seg-" << E(s.id) << "\" data-segment=\""
    << E(s.id) << "\" data-task=\"" << E(s.task) << "\" data-states=\"" << E(states_attr)
    << "\" data-visible=\"1\">\n";
  h << "<h2>episode " << s.episode << " · frames " << s.from << "–" << s.to;
  if (!s.label.empty()) h << "<span class=\"label\">" << E(s.label) << "</span>";
  if (problem) {
    int failed = 0, contradicted = 0;
    for (const auto& a : sv.aspects) {
      failed += a.state == "failed";
      contradicted += a.state == "contradicted";
    }
    h << "<span class=\"flag\">⚠ ";
    if (failed) h << failed << " failed";
    if (failed && contradicted) h << ", ";
    if (contradicted) h << contradicted << " contradicted";
    h << "</span>";
  }
  h << "</h2>\n<p class=\"meta\">task: <span class=\"task\">" << E(s.task.empty() ? "(none)" : s.task)
    << "</span> · dataset <code>" << E(row.dataset_id) << "</code> · primitive " << (s.primitive_index + 1) << "/"
    << s.primitive_count << " (" << segment::StrategyName(s.strategy) << ")";
  if (!s.prev_label.empty() || !s.next_label.empty())
    h << " · between “" << E(s.prev_label) << "” and “" << E(s.next_label) << "”";
  h << " · segment <code>" << E(s.id) << "</code></p>\n";
  if (!sv.thumbs.empty()) {
    h << "<div class=\"thumbs\">";
    for (const auto& t : sv.thumbs)
      h << "<figure><img src=\"" << E(t.path) << "\" width=\"" << t.width << "\" height=\"" << t.height
        << "\" alt=\"frame " << t.frame << "\" loading=\"lazy\"><figcaption>frame " << t.frame
        << "</figcaption></figure>";
    h << "</div>\n";
  }
  if (!sv.thumbs_note.empty()) h << "<p class=\"thumbs-note\">" << E(sv.thumbs_note) << "</p>\n";
  h << "<div class=\"aspects\">\n";
  for (const auto& a : sv.aspects) RenderAspect(h, a);
  h << "</div>\n</article>\n";
}

}  // namespace

std::string RenderHtml(const ViewData& data, const std::string& nonce) {
  const PageSummary sum = Summarise(data);
  auto E = HtmlEscape;

  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
    << "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src 'self' file: data:; "
       "style-src 'unsafe-inline'; script-src 'nonce-" << nonce << "'; base-uri 'none'; form-action 'none'\">\n"
    << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
    << "<title>DeMiAn annotations — " << E(fs::path(data.store_path).filename().string()) << "</title>\n";
  h << "<style>\n" << PageCss() << "</style>\n</head>\n<body>\n";

  RenderHeader(h, data, sum);
  h << "<main id=\"segments\">\n";
  if (data.segments.empty()) h << "<p class=\"empty\" id=\"no-segments\">The store lists no segments.</p>\n";
  for (const auto& sv : data.segments) RenderCard(h, sv);
  h << "</main>\n";

  // The page's only script (page.js); it reads nothing but the DOM and the URL fragment.
  h << "<script nonce=\"" << nonce << "\">\n" << PageJs() << "</script>\n</body>\n</html>\n";
  return h.str();
}

Result<ViewSummary> WriteView(const ViewOptions& o) {
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  DEMIAN_ASSIGN_OR_RETURN(auto data, LoadView(o));
  fs::path out = o.out;
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec))
    return Status::InvalidArgument(out.string() + ": exists and is not a directory");
  fs::create_directories(out, ec);
  if (ec) return Status::Io("cannot create " + out.string() + ": " + ec.message());
  // Thumbnails of an earlier view of this directory would otherwise linger; only our *.jpg go.
  if (fs::is_directory(out / "thumbs", ec)) {
    for (const auto& e : fs::directory_iterator(out / "thumbs", ec))
      if (e.is_regular_file() && e.path().extension() == ".jpg") fs::remove(e.path(), ec);
  }
  ViewSummary sum;
  WriteThumbnails(o, out, data, &sum.thumbnails);
  fs::path index = out / "index.html";
  DEMIAN_RETURN_IF_ERROR(WriteFileAtomically(index, RenderHtml(data, Nonce())));
  sum.index = index.string();
  sum.segments = static_cast<int64_t>(data.segments.size());
  for (const auto& s : data.segments)
    for (const auto& a : s.aspects) {
      sum.annotations += a.row ? 1 : 0;
      sum.failed += a.state == "failed";
      sum.contradicted += a.state == "contradicted";
      sum.pending += a.state == "pending";
    }
  sum.notes = data.notes;
  return sum;
}

}  // namespace demian::view
