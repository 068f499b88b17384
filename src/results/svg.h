// svg.h — hand-written SVG plots of reports and frontiers (no plotting dependency).
//
// Each function returns a complete standalone SVG 1.1 document (UTF-8, XML-escaped labels) that
// browsers and rsvg render:
//   HeatmapSvg    task x condition grid of one report block; colour is relative within each
//                 column (so the per-task winner stands out even where all rates are low), the
//                 value is printed in every cell, the per-column best among the five
//                 training-time rows has a thick black frame and a triangle, the best including
//                 the instructor a dashed orange frame; the oracle row is shown last, unframed.
//                 Columns are headed by the suite's short task names (suite.h TaskLabel); the
//                 rotated headers are kept inside the viewBox however long they are.
//   AveragesSvg   bar chart of every row's headline value (the suite's last summary column,
//                 e.g. Avg.), one group of bars per architecture.
//   CompositeSvg  grouped bars of one composite block: per metric (phase-1 .. phase-k,
//                 full-task) one bar per configuration, mean over tasks; the per-metric best
//                 (bold in the tables) carries a triangle; missing values are left out.
//   FrontierSvg   success vs total FLOPs (log10 x axis) for the baseline and the charged
//                 annotated curve, with the baseline's best as a dashed line and the match point.
//
// Thread-safety: pure functions.
#pragma once

#include <string>

#include "results/composite.h"
#include "results/frontier.h"
#include "results/report.h"

namespace demian::results {

std::string HeatmapSvg(const Report& report, size_t block_index);
std::string AveragesSvg(const Report& report);
std::string CompositeSvg(const CompositeReport& report, size_t block_index);
std::string FrontierSvg(const FrontierResult& result);

// An upper estimate of the width in px of `text` set at `font_size` px in the plots' font (no
// font is measured: plain SVG has no text metrics); layouts use it so that labels, the heatmap's
// rotated column headers included, stay inside the viewBox.
double TextWidthEstimate(const std::string& text, double font_size);

// Text with &, <, >, " and ' replaced by entities.
std::string XmlEscape(const std::string& text);

}  // namespace demian::results
