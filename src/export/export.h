// export.h — writing a store's annotations out for users' code and trainers.
//
//   jsonl / parquet: one record per segment:
//     {segment_id, dataset_id, episode_index, from_frame, to_frame, task, label,
//      annotations: {<aspect>: {text, status, grounding, backend, model}}}
//     When the store holds several annotations of one (segment, aspect) — different backends,
//     models or prompt versions — the filter picks them (backend/model); otherwise an `ok` one
//     wins over others, then the most recent.
//   lerobot: a copy of the source LeRobot dataset at `out` whose data parquet files gain a
//     `language_persistent` column: for every frame row, the list of the annotations of the
//     segment holding that frame, one struct per (segment, aspect) with role = "assistant",
//     content = the text, style = the aspect, timestamp = the segment's start in seconds,
//     camera = NULL, tool_calls = NULL; and a `language_events` column (an empty list per frame:
//     DeMiAn writes no events; a source's own column is kept). meta/info.json declares both as
//     features {"dtype": "language", "shape": [1], "names": null} (lerobot_language.h). Every
//     other column keeps its name and type; meta/ is copied; videos are symbolic links to the
//     source files, not copies.
//
// Thread-safety: functions open their own connections; do not export into a path another
// process is writing.
#pragma once

#include <string>

#include "common/status.h"

namespace demian::exporter {

struct ExportOptions {
  std::string store;
  std::string out;
  std::string format = "jsonl";  // jsonl | parquet | lerobot
  std::string backend;           // "" = any
  std::string model;             // "" = any
  std::string dataset;           // lerobot: source dataset (default: the root recorded in the store)
};

struct ExportSummary {
  int64_t segments = 0;
  int64_t annotations = 0;
  int64_t files = 0;  // data files written (lerobot)
};

Result<ExportSummary> Export(const ExportOptions& options);

}  // namespace demian::exporter
