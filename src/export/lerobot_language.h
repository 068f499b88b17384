// lerobot_language.h — the two language columns of a LeRobot dataset as LeRobot's annotation
// pipeline writes them, for `demian export --format lerobot`.
//
// Contract (LeRobot's annotated datasets; its annotation tooling refuses metadata without it):
//   * data parquet: `language_persistent` (the annotations valid over a span, repeated on each of
//     its frames) and `language_events` (things said at one frame), both a list of
//     struct(role, content, style, timestamp, camera, tool_calls) per frame row; an empty list
//     when there is nothing.
//   * meta/info.json `features` declares both as {"dtype": "language", "shape": [1], "names": null}.
// DeMiAn's annotations are persistent (one per segment and aspect); it writes no events, so
// `language_events` is an empty list on every frame unless the source already had the column
// (then it is kept as it was).
//
// Thread-safety: pure functions; DeclareLanguageFeatures rewrites one file.
#pragma once

#include <set>
#include <string>

#include "common/status.h"

namespace demian::exporter {

// The SQL select-list tail (", <expr> AS language_events") that adds an empty language_events
// list, or "" when `source_columns` already holds one (SELECT d.* keeps it).
std::string LanguageEventsColumn(const std::set<std::string>& source_columns);

// Adds (or corrects) the `language_persistent` and `language_events` feature declarations of
// the info.json at `path`, keeping every other key. kNotFound / kCorrupt name the file.
Status DeclareLanguageFeatures(const std::string& path);

}  // namespace demian::exporter
