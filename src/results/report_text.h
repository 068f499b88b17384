// report_text.h — how report.h's and composite.h's tables write their values and names: the
// two-decimal display, escaping for Markdown, LaTeX and CSV, and the episode-count cells.
//
// Internal to src/results/. Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "results/ratio.h"

namespace demian::results::text {

std::string Join(const std::vector<std::string>& v, const std::string& sep);
std::string CsvField(const std::string& s);
std::string LatexEscape(const std::string& s);
std::string MdEscape(const std::string& s);

// ".47" (FormatFixed) / "+.47" (FormatSigned); "—" for no value.
std::string Display(const std::optional<Ratio>& v);
std::string DisplaySigned(const std::optional<Ratio>& v);

// An architecture's name, "(all)" for the unnamed block.
std::string ArchLabel(const std::string& a);

// A cell of successes over episodes: " k/n [low, high] |" with the 95% Wilson interval.
std::string CountsCell(int64_t successes, int64_t trials);

// The same counts in a JSON cell: successes, trials, wilson95.
void AddCounts(nlohmann::json& cell, int64_t successes, int64_t trials);

// The short names the tables use and the texts they stand for, one line; "" when none is used.
std::string LegendLine(const std::vector<std::pair<std::string, std::string>>& named);

}  // namespace demian::results::text
