// view.h — `demian view`: a static HTML page of an annotation store, for people checking what
// a run produced.
//
// WriteView reads the store (read-only; a running `demian annotate` may hold it, see below),
// decodes a few uniformly spaced frames of every listed segment from its dataset as JPEG
// thumbnails, and writes
//   OUT/index.html                 one self-contained page: inline style and script, no network,
//                                  opens from disk (file://) in any browser;
//   OUT/thumbs/<segment>_<k>.jpg   the thumbnails, k = 0 .. thumbs-1, referenced relatively.
// Per segment (one card, `<article class="seg">`): dataset id, episode, frame span, label, task,
// primitive position, thumbnails; per aspect (the four of the paper, then any other aspect the
// store holds): a state, the caption or the error, grounding, tokens in/out/cached, attempts,
// latency, backend/model, and how many other versions the store holds.
//
// States: ok | contradicted (ok but the grounding check contradicted it) | failed | abstained |
// unavailable | pending (the segment is listed but has no annotation of that aspect). When the
// store holds several annotations of one (segment, aspect) — several backends, models or prompt
// versions — the one shown follows `demian export`'s rule: an ok one first, then the most
// recent; ViewOptions::backend/model restrict the candidates.
//
// The page's script filters cards by task, aspect and state (the `problem` state = failed or
// contradicted, one click away); filters are mirrored in the URL fragment,
// index.html#task=T&aspect=A&status=S (URLSearchParams encoding), so a link reproduces a view.
// The script marks each card with data-visible="1"/"0" (and the `hidden` attribute) and each
// aspect row likewise, so tests and other tools can read the outcome from the DOM.
//
// Untrusted text: captions come from a VLM and every string from the store (task, labels,
// errors, ids) is HTML-escaped into element text or quoted attributes; no store text is ever
// placed inside the script. A Content-Security-Policy with a per-page nonce additionally
// refuses any script the page did not write itself.
//
// Datasets: thumbnails come from ViewOptions::dataset for the segments whose dataset id matches
// it, otherwise from the dataset_root recorded with each segment. When a dataset cannot be
// opened or a video not decoded, the page still renders and says, per card and at the top, why
// the thumbnails are unavailable.
//
// Thread-safety: WriteView opens its own connection; functions are reentrant. Do not write two
// views into one directory at once.
//
// Errors: kNotFound — the store file is missing; kCorrupt — it is not a DeMiAn store; kLocked —
// another process is writing it (store::Store::OpenReadOnly);
// kInvalidArgument — bad options; kIo — the output cannot be written (the message names the
// path). Dataset and video problems are not errors (see above).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "store/store.h"
#include "view/html.h"

namespace demian::view {

struct ViewOptions {
  std::string store;
  std::string out;        // directory; created if absent
  std::string dataset;    // "" = the dataset_root recorded with each segment
  std::string camera;     // "" = the first camera with files
  int thumbs = 4;         // thumbnails per segment, 0..16; 0 = none
  int thumb_width = 192;  // pixels; height keeps the aspect ratio
  int64_t limit = -1;     // list at most this many segments (store order); -1 = all
  std::string backend;    // "" = any
  std::string model;      // "" = any
  bool problems_only = false;  // list only segments with a failed or contradicted annotation
};

// One (segment, aspect) as shown.
struct AspectView {
  std::string aspect;
  std::string state;  // ok | contradicted | failed | abstained | unavailable | pending
  std::optional<store::AnnotationRow> row;  // absent when pending
  int other_versions = 0;  // further annotations of this (segment, aspect) not shown
};

struct Thumb {
  std::string path;  // relative to the page, e.g. thumbs/<segment>_0.jpg
  int64_t frame = 0;  // episode-relative frame index
  int width = 0, height = 0;
};

struct SegmentView {
  store::SegmentRow segment;
  std::vector<AspectView> aspects;
  std::vector<Thumb> thumbs;
  std::string thumbs_note;          // why there are none (or fewer), "" when all is well
};

struct ViewData {
  std::string store_path;
  std::vector<SegmentView> segments;
  int64_t segments_in_store = 0;
  std::vector<std::string> notes;  // page-level notices (thumbnails unavailable, limits)
};

// Reads the store into ViewData (no thumbnails yet). The order is the store's: dataset,
// episode, first frame.
Result<ViewData> LoadView(const ViewOptions& options);

// The page for `data`. `nonce` is the CSP nonce of the page's own script (any [A-Za-z0-9]).
std::string RenderHtml(const ViewData& data, const std::string& nonce);

struct ViewSummary {
  std::string index;  // OUT/index.html
  int64_t segments = 0;
  int64_t annotations = 0;
  int64_t thumbnails = 0;
  int64_t failed = 0;
  int64_t contradicted = 0;
  int64_t pending = 0;
  std::vector<std::string> notes;
};

Result<ViewSummary> WriteView(const ViewOptions& options);

}  // namespace demian::view
