// `demian view STORE [--dataset D] --out DIR`: a static HTML page of a store's annotations with
// frame thumbnails, filterable by task, aspect and status (see view/view.h).
#include <CLI/CLI.hpp>

#include <cstdio>

#include "cli/command.h"
#include "view/view.h"

namespace demian::cli {
namespace {

int RunView(int argc, char** argv) {
  CLI::App app{"Write a static HTML page (DIR/index.html, thumbnails in DIR/thumbs/) listing a store's segments\n"
               "with sampled frames, the four captions, statuses, grounding and tokens; it filters by task,\n"
               "aspect and status (also from the URL: index.html#status=failed&task=...) and opens from disk.",
               "demian view"};
  view::ViewOptions o;
  app.add_option("store", o.store, "Annotation store (DuckDB file)")->required();
  app.add_option("--out", o.out, "Output directory (created if absent)")->required();
  app.add_option("--dataset", o.dataset, "Dataset to take thumbnails from (default: the path recorded in the store)");
  app.add_option("--camera", o.camera, "Camera key for thumbnails (default: the first camera with files)");
  app.add_option("--thumbs", o.thumbs, "Thumbnails per segment (0 = none)")->check(CLI::Range(0, 16))->capture_default_str();
  app.add_option("--thumb-width", o.thumb_width, "Thumbnail width in pixels")->check(CLI::Range(16, 1024))->capture_default_str();
  app.add_option("--limit", o.limit, "List at most this many segments")->check(CLI::NonNegativeNumber);
  app.add_flag("--problems", o.problems_only, "List only segments with a failed or contradicted annotation");
  app.add_option("--backend", o.backend, "Only annotations of this backend");
  app.add_option("--model", o.model, "Only annotations of this model");
  DEMIAN_PARSE(app, argc, argv);
  auto s = view::WriteView(o);
  if (!s.ok()) return Fail("view", s.status());
  for (const auto& n : s->notes) std::fprintf(stderr, "demian view: note: %s\n", n.c_str());
  std::fprintf(stderr,
               "demian view: %lld segments, %lld annotations (%lld failed, %lld contradicted, %lld pending), "
               "%lld thumbnails -> %s\n",
               static_cast<long long>(s->segments), static_cast<long long>(s->annotations),
               static_cast<long long>(s->failed), static_cast<long long>(s->contradicted),
               static_cast<long long>(s->pending), static_cast<long long>(s->thumbnails), s->index.c_str());
  std::printf("%s\n", s->index.c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("view", "static HTML page of a store's annotations with thumbnails and filters", RunView);

}  // namespace demian::cli
