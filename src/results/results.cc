#include "results/results.h"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "common/text.h"

namespace demian::results {
namespace {

std::string Trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return std::string(s.substr(b, e - b));
}

// Lower-case with every run of non-alphanumerics as one '_', for matching display names.
std::string MatchKey(std::string_view s) {
  std::string out;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (!out.empty() && out.back() != '_') {
      out += '_';
    }
  }
  while (!out.empty() && out.back() == '_') out.pop_back();
  return out;
}

const std::map<std::string, std::string>& Aliases() {
  static const std::map<std::string, std::string> aliases = {
      {"baseline", "baseline"},
      {"baseline_task_only", "baseline"},
      {"task_only", "baseline"},
      {"no_annotation", "baseline"},
      {"baseline_no_annotation", "baseline"},
      {"physical_motion", "physical_motion"},
      {"gt_physical_motion", "physical_motion"},
      {"scene_composition", "scene_composition"},
      {"gt_scene_composition", "scene_composition"},
      {"arm_pose", "arm_pose"},
      {"gt_arm_pose", "arm_pose"},
      {"reasoning", "reasoning"},
      {"gt_reasoning", "reasoning"},
      {"instructor", "instructor"},
      {"w_instructor", "instructor"},
      {"with_instructor", "instructor"},
      {"sft_instructor", "instructor"},
      {"learned_instructor", "learned_instructor"},
      {"w_learned_instructor", "learned_instructor"},
      {"random", "random"},
      {"random_aspect", "random"},
      {"random_per_episode_aspect", "random"},
      {"oracle", "oracle"},
      {"per_task_best", "oracle"},
      {"per_task_oracle", "oracle"},
      {"per_task_best_oracle", "oracle"},
  };
  return aliases;
}

}  // namespace

std::string CanonicalCondition(std::string_view name) {
  auto it = Aliases().find(MatchKey(name));
  if (it != Aliases().end()) return it->second;
  return Lower(Trim(name));
}

std::string DisplayCondition(std::string_view c) {
  if (c == "baseline") return "Baseline";
  if (c == "physical_motion") return "Physical Motion";
  if (c == "scene_composition") return "Scene Composition";
  if (c == "arm_pose") return "Arm Pose";
  if (c == "reasoning") return "Reasoning";
  if (c == "instructor") return "w/ instructor";
  if (c == "learned_instructor") return "w/ learned instructor";
  if (c == "random") return "Random aspect";
  if (c == "oracle") return "Per-task Best (oracle)";
  return std::string(c);
}

bool IsTrainingCondition(std::string_view c) {
  return std::find(std::begin(kTrainingConditions), std::end(kTrainingConditions), c) != std::end(kTrainingConditions);
}

std::vector<std::string> Results::Architectures() const {
  std::vector<std::string> out;
  for (const auto& r : records_)
    if (std::find(out.begin(), out.end(), r.architecture) == out.end()) out.push_back(r.architecture);
  return out;
}

std::vector<std::string> Results::TaskKeys(std::string_view architecture) const {
  std::vector<std::string> out;
  for (const auto& r : records_) {
    if (r.architecture != architecture) continue;
    std::string k = r.TaskKey();
    if (std::find(out.begin(), out.end(), k) == out.end()) out.push_back(k);
  }
  return out;
}

std::vector<std::string> Results::Conditions(std::string_view architecture) const {
  std::vector<std::string> out;
  for (const auto& r : records_) {
    if (r.architecture != architecture) continue;
    if (std::find(out.begin(), out.end(), r.condition) == out.end()) out.push_back(r.condition);
  }
  return out;
}

const Record* Results::Find(std::string_view architecture, std::string_view task_key,
                            std::string_view condition) const {
  for (const auto& r : records_)
    if (r.architecture == architecture && r.condition == condition && r.TaskKey() == task_key) return &r;
  return nullptr;
}

// ---- CSV ------------------------------------------------------------------------------------

Result<CsvTable> ParseCsv(std::string_view text, std::string_view name) {
  CsvTable table;
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // UTF-8 BOM
  std::vector<std::string> row;
  std::string field;
  size_t line = 1, row_line = 1;
  bool in_quotes = false, field_quoted = false, row_has_content = false;
  auto end_field = [&] {
    row.push_back(std::move(field));
    field.clear();
    field_quoted = false;
  };
  auto end_row = [&] {
    end_field();
    // A blank line is not a row (a trailing newline or spacing between blocks).
    if (row_has_content || row.size() > 1) {
      table.rows.push_back(std::move(row));
      table.line_of_row.push_back(row_line);
    }
    row.clear();
    row_has_content = false;
  };
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (in_quotes) {
      if (c == '"') {
        if (i + 1 < text.size() && text[i + 1] == '"') {
          field += '"';
          ++i;
        } else {
          in_quotes = false;
        }
      } else {
        if (c == '\n') ++line;
        field += c;
      }
      continue;
    }
    if (c == '"') {
      if (!field.empty() || field_quoted) {
        return Status::Corrupt(std::string(name) + ":" + std::to_string(line) +
                               ": a quote inside an unquoted field (quote the whole field and double inner quotes)");
      }
      in_quotes = field_quoted = row_has_content = true;
    } else if (c == ',') {
      end_field();
      row_has_content = true;
    } else if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') {
      // CRLF: the '\n' ends the row.
    } else if (c == '\n') {
      end_row();
      ++line;
      row_line = line;
    } else {
      if (field_quoted) {
        return Status::Corrupt(std::string(name) + ":" + std::to_string(line) + ": text after a closing quote");
      }
      if (!std::isspace(static_cast<unsigned char>(c))) row_has_content = true;
      field += c;
    }
  }
  if (in_quotes) return Status::Corrupt(std::string(name) + ":" + std::to_string(row_line) + ": unterminated quoted field");
  if (!field.empty() || !row.empty() || row_has_content) end_row();
  return table;
}

// ---- shared row handling ----------------------------------------------------------------

namespace {

// One input row as column -> text, plus where it came from.
struct RawRow {
  std::unordered_map<std::string, std::string> values;
  std::string where;  // "path:line"
  std::string Get(const std::string& key) const {
    auto it = values.find(key);
    return it == values.end() ? std::string() : Trim(it->second);
  }
};

enum class Shape { kEpisode, kCounts, kRate };

struct Accum {
  Record record;
  Shape shape = Shape::kRate;
  int64_t successes = 0, trials = 0;
  std::set<std::pair<std::string, std::string>> episodes;  // (seed, episode)
  std::vector<int64_t> phases;                              // per-episode phases_reached
  bool has_phases = false;
};

Result<int64_t> ParseCount(const std::string& text, const std::string& what) {
  DEMIAN_ASSIGN_OR_RETURN(Ratio r, ParseDecimal(text, what));
  if (r.den() != 1 || r.num() < 0) return Status::InvalidArgument(what + ": '" + text + "' is not a non-negative integer");
  return r.num();
}

Result<bool> ParseSuccess(const std::string& text, const std::string& what) {
  std::string t = Lower(text);
  if (t == "1" || t == "1.0" || t == "true" || t == "yes" || t == "success") return true;
  if (t == "0" || t == "0.0" || t == "false" || t == "no" || t == "failure" || t == "fail") return false;
  return Status::InvalidArgument(what + ": success '" + text + "' must be 0/1 or true/false");
}

Result<Ratio> ParseRate(const std::string& text, const std::string& what, Units units) {
  DEMIAN_ASSIGN_OR_RETURN(Ratio r, ParseDecimal(text, what));
  if (units == Units::kPercent) r = r / Ratio(100, 1);
  if (r < Ratio(0, 1)) return Status::InvalidArgument(what + ": " + text + " is negative; success rates lie in [0,1]");
  if (r > Ratio(1, 1)) {
    if (units == Units::kPercent) return Status::InvalidArgument(what + ": " + text + "% is above 100%");
    return Status::InvalidArgument(what + ": " + text +
                                   " is above 1; values are fractions in [0,1] (pass --units percent if the file holds percent)");
  }
  return r;
}

// Phase columns of a rate row: phase1, phase_1, phase1_sr, ... -> k.
int PhaseColumnIndex(const std::string& column) {
  if (column.rfind("phase", 0) != 0) return 0;
  std::string rest = column.substr(5);
  if (!rest.empty() && rest.front() == '_') rest.erase(0, 1);
  if (rest.size() > 3 && rest.substr(rest.size() - 3) == "_sr") rest.erase(rest.size() - 3);
  if (rest.empty() || rest.size() > 2 || !std::all_of(rest.begin(), rest.end(), ::isdigit)) return 0;
  int k = std::stoi(rest);
  return k >= 1 ? k : 0;
}

class Aggregator {
 public:
  explicit Aggregator(const LoadOptions& options) : options_(options) {}

  Status Add(const RawRow& row) {
    const std::string& where = row.where;
    std::string task = row.Get("task");
    std::string condition_text = row.Get("condition");
    if (task.empty()) return Status::InvalidArgument(where + ": empty or missing 'task'");
    if (condition_text.empty()) return Status::InvalidArgument(where + ": empty or missing 'condition'");
    Record key;
    key.architecture = row.Get("architecture");
    key.task = task;
    key.split = row.Get("split");
    key.condition = CanonicalCondition(condition_text);
    key.source = where;

    Shape shape;
    if (!row.Get("sr").empty()) {
      shape = Shape::kRate;
    } else if (!row.Get("successes").empty() || !row.Get("trials").empty()) {
      shape = Shape::kCounts;
    } else if (!row.Get("success").empty()) {
      shape = Shape::kEpisode;
    } else {
      return Status::InvalidArgument(where + ": the row has no outcome: fill 'success' (per episode), "
                                     "'successes' and 'trials', or 'sr'");
    }

    std::string id = key.architecture + '\x1f' + key.task + '\x1f' + key.split + '\x1f' + key.condition;
    auto [it, inserted] = index_.try_emplace(id, accums_.size());
    if (inserted) {
      accums_.push_back(Accum{});
      accums_.back().record = key;
      accums_.back().shape = shape;
    }
    Accum& acc = accums_[it->second];
    std::string what_key = key.TaskKey() + " / " + key.condition + (key.architecture.empty() ? "" : " / " + key.architecture);
    if (!inserted && (acc.shape != Shape::kEpisode || shape != Shape::kEpisode)) {
      return Status::InvalidArgument(where + ": a second row for " + what_key + " (first at " + acc.record.source +
                                     "); only per-episode rows may repeat a key");
    }

    switch (shape) {
      case Shape::kRate: {
        DEMIAN_ASSIGN_OR_RETURN(acc.record.sr, ParseRate(row.Get("sr"), where + ": sr", options_.units));
        std::map<int, Ratio> phases;
        for (const auto& [column, value] : row.values) {
          int k = PhaseColumnIndex(column);
          if (k == 0 || Trim(value).empty()) continue;
          DEMIAN_ASSIGN_OR_RETURN(phases[k], ParseRate(Trim(value), where + ": " + column, options_.units));
        }
        if (!phases.empty()) {
          if (phases.rbegin()->first != static_cast<int>(phases.size()))
            return Status::InvalidArgument(where + ": phase columns must be phase1..phaseK without gaps");
          for (auto& [k, v] : phases) acc.record.phase_sr.push_back(v);
        }
        break;
      }
      case Shape::kCounts: {
        if (row.Get("successes").empty() || row.Get("trials").empty())
          return Status::InvalidArgument(where + ": 'successes' and 'trials' must both be filled");
        DEMIAN_ASSIGN_OR_RETURN(int64_t s, ParseCount(row.Get("successes"), where + ": successes"));
        DEMIAN_ASSIGN_OR_RETURN(int64_t t, ParseCount(row.Get("trials"), where + ": trials"));
        if (t == 0) return Status::InvalidArgument(where + ": trials is 0");
        if (s > t) return Status::InvalidArgument(where + ": successes " + std::to_string(s) + " exceed trials " + std::to_string(t));
        acc.successes = s;
        acc.trials = t;
        break;
      }
      case Shape::kEpisode: {
        DEMIAN_ASSIGN_OR_RETURN(bool ok, ParseSuccess(row.Get("success"), where));
        std::string seed = row.Get("seed"), episode = row.Get("episode");
        if (!episode.empty() && !acc.episodes.insert({seed, episode}).second) {
          return Status::InvalidArgument(where + ": episode " + episode + (seed.empty() ? "" : " of seed " + seed) +
                                         " of " + what_key + " appears twice");
        }
        std::string pr = row.Get("phases_reached");
        if (acc.trials > 0 && pr.empty() == acc.has_phases) {
          return Status::InvalidArgument(where + ": phases_reached is filled for some episodes of " + what_key +
                                         " but not others");
        }
        if (!pr.empty()) {
          DEMIAN_ASSIGN_OR_RETURN(int64_t p, ParseCount(pr, where + ": phases_reached"));
          if (p > 64) return Status::InvalidArgument(where + ": phases_reached " + pr + " is implausibly large (max 64)");
          acc.phases.push_back(p);
          acc.has_phases = true;
        }
        acc.successes += ok ? 1 : 0;
        acc.trials += 1;
        acc.record.episodes.push_back({episode.empty() ? std::string() : seed + "/" + episode, ok});
        break;
      }
    }
    return Status::Ok();
  }

  Results Finish() {
    Results results;
    for (Accum& acc : accums_) {
      Record r = std::move(acc.record);
      if (acc.shape != Shape::kRate) {
        r.successes = acc.successes;
        r.trials = acc.trials;
        r.sr = Ratio(acc.successes, acc.trials);
      }
      if (acc.has_phases) {
        // A composite task has at least one phase: when no episode reached any, phase-1 is 0.
        int64_t max_phase = std::max<int64_t>(1, *std::max_element(acc.phases.begin(), acc.phases.end()));
        for (int64_t k = 1; k <= max_phase; ++k) {
          int64_t reached = std::count_if(acc.phases.begin(), acc.phases.end(), [k](int64_t p) { return p >= k; });
          r.phase_sr.push_back(Ratio(reached, acc.trials));
        }
      }
      results.Add(std::move(r));
    }
    return results;
  }

 private:
  LoadOptions options_;
  std::vector<Accum> accums_;
  std::unordered_map<std::string, size_t> index_;
};

std::string NormalizeColumn(std::string_view c) {
  std::string k = Lower(Trim(c));
  if (k == "arch") return "architecture";
  if (k == "success_rate") return "sr";
  return k;
}

}  // namespace

Result<Results> ParseResultsCsv(std::string_view text, std::string_view name, const LoadOptions& options) {
  DEMIAN_ASSIGN_OR_RETURN(CsvTable table, ParseCsv(text, name));
  if (table.rows.empty()) return Status::InvalidArgument(std::string(name) + ": empty file (expected a header row)");
  std::vector<std::string> header;
  for (const auto& h : table.rows[0]) header.push_back(NormalizeColumn(h));
  for (const char* required : {"task", "condition"}) {
    if (std::find(header.begin(), header.end(), required) == header.end())
      return Status::InvalidArgument(std::string(name) + ":" + std::to_string(table.line_of_row[0]) +
                                     ": header has no '" + required + "' column");
  }
  Aggregator agg(options);
  for (size_t r = 1; r < table.rows.size(); ++r) {
    const auto& fields = table.rows[r];
    std::string where = std::string(name) + ":" + std::to_string(table.line_of_row[r]);
    if (fields.size() != header.size())
      return Status::Corrupt(where + ": " + std::to_string(fields.size()) + " fields, the header has " +
                             std::to_string(header.size()));
    RawRow row;
    row.where = where;
    for (size_t c = 0; c < header.size(); ++c) row.values[header[c]] = fields[c];
    DEMIAN_RETURN_IF_ERROR(agg.Add(row));
  }
  if (table.rows.size() == 1) return Status::InvalidArgument(std::string(name) + ": no data rows");
  return agg.Finish();
}

Result<Results> ParseResultsJsonl(std::string_view text, std::string_view name, const LoadOptions& options) {
  Aggregator agg(options);
  size_t line_no = 0, rows = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t nl = text.find('\n', pos);
    std::string_view line = text.substr(pos, nl == std::string_view::npos ? std::string_view::npos : nl - pos);
    pos = nl == std::string_view::npos ? text.size() + 1 : nl + 1;
    ++line_no;
    std::string trimmed = Trim(line);
    if (trimmed.empty()) continue;
    std::string where = std::string(name) + ":" + std::to_string(line_no);
    nlohmann::json j = nlohmann::json::parse(trimmed, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) return Status::Corrupt(where + ": not valid JSON");
    if (!j.is_object()) return Status::Corrupt(where + ": expected a JSON object per line");
    RawRow row;
    row.where = where;
    for (auto it = j.begin(); it != j.end(); ++it) {
      const auto& v = it.value();
      std::string s;
      if (v.is_string()) {
        s = v.get<std::string>();
      } else if (v.is_boolean()) {
        s = v.get<bool>() ? "true" : "false";
      } else if (v.is_number()) {
        // nlohmann prints the shortest text that round-trips, so 0.475 comes back as "0.475"
        // and is then parsed exactly.
        s = v.dump();
      } else if (v.is_null()) {
        s = "";
      } else {
        return Status::InvalidArgument(where + ": field '" + it.key() + "' must be a string, number or boolean");
      }
      row.values[NormalizeColumn(it.key())] = s;
    }
    DEMIAN_RETURN_IF_ERROR(agg.Add(row));
    ++rows;
  }
  if (rows == 0) return Status::InvalidArgument(std::string(name) + ": no data rows");
  return agg.Finish();
}

Result<Results> LoadResults(const std::string& path, const LoadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open results file");
  in.seekg(0, std::ios::end);
  std::streamoff size = in.tellg();
  in.seekg(0);
  if (size < 0) return Status::Io(path + ": cannot read");
  if (static_cast<size_t>(size) > options.max_bytes)
    return Status::InvalidArgument(path + ": " + std::to_string(size) + " bytes is larger than the limit of " +
                                   std::to_string(options.max_bytes));
  std::string text(static_cast<size_t>(size), '\0');
  in.read(text.data(), size);
  if (!in) return Status::Io(path + ": read failed");
  std::string ext = Lower(path.size() >= 6 ? path.substr(path.size() - 6) : path);
  bool jsonl = ext.ends_with(".jsonl") || ext.ends_with(".json") || ext.ends_with("ndjson");
  return jsonl ? ParseResultsJsonl(text, path, options) : ParseResultsCsv(text, path, options);
}

}  // namespace demian::results
