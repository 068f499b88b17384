#include "store/merge.h"

#include <nlohmann/json.hpp>

#include <filesystem>

#include "sql/duck.h"
#include "store/store.h"

namespace demian::store {

namespace {

std::string JoinSet(const std::set<std::string>& s) {
  std::string out;
  for (const auto& v : s) out += (out.empty() ? "" : ", ") + (v.empty() ? std::string("''") : v);
  return out.empty() ? "none" : out;
}

bool Empty(const StoreProfile& p) { return p.segments == 0 && p.annotations == 0; }

}  // namespace

Result<StoreProfile> ProfileStore(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return Status::NotFound("store not found: " + path);
  DEMIAN_ASSIGN_OR_RETURN(auto con, sql::Connection::Open(":memory:"));
  if (Status s = con.Execute("ATTACH " + sql::Quote(path) + " AS p (READ_ONLY)"); !s.ok())
    return Status(s.code() == StatusCode::kCorrupt ? StatusCode::kCorrupt : StatusCode::kIo,
                  path + ": cannot open the store read-only (" + s.message() + ")");
  StoreProfile p;
  p.path = path;
  auto not_store = [&](const Status& s) {
    return Status::Corrupt(path + ": not a DeMiAn annotation store (" + s.message() + ")");
  };
  auto segs = con.Query("SELECT dataset_id, count(*) FROM p.segments GROUP BY 1 ORDER BY 1");
  if (!segs.ok()) return not_store(segs.status());
  for (size_t r = 0; r < segs->rows(); ++r) {
    p.datasets.insert(segs->IsNull(0, r) ? "" : segs->String(0, r));
    p.segments += segs->Int(1, r);
  }
  auto anns = con.Query(
      "SELECT backend, model, aspect, prompt_hash, status, count(*) FROM p.annotations GROUP BY ALL");
  if (!anns.ok()) return not_store(anns.status());
  for (size_t r = 0; r < anns->rows(); ++r) {
    auto str = [&](size_t c) { return anns->IsNull(c, r) ? std::string() : anns->String(c, r); };
    p.runs.insert(str(0) + "/" + str(1));
    p.prompts[str(2)].insert(str(3));
    const int64_t n = anns->Int(5, r);
    p.by_status[str(4)] += n;
    p.annotations += n;
  }
  (void)con.Execute("DETACH p");
  return p;
}

Status CheckMergeable(const StoreProfile& reference, const StoreProfile& candidate) {
  if (Empty(reference) || Empty(candidate)) return Status::Ok();
  const std::string which = candidate.path + " and " + reference.path;
  if (!reference.datasets.empty() && !candidate.datasets.empty() && reference.datasets != candidate.datasets)
    return Status::InvalidArgument(which + " hold different datasets (" + JoinSet(candidate.datasets) + " vs " +
                                   JoinSet(reference.datasets) + "); --allow-mixed merges them anyway");
  if (!reference.runs.empty() && !candidate.runs.empty() && reference.runs != candidate.runs)
    return Status::InvalidArgument(which + " hold different backends/models (" + JoinSet(candidate.runs) + " vs " +
                                   JoinSet(reference.runs) + "); --allow-mixed merges them anyway");
  for (const auto& [aspect, hashes] : candidate.prompts) {
    auto it = reference.prompts.find(aspect);
    if (it == reference.prompts.end() || it->second == hashes) continue;
    return Status::InvalidArgument(which + " were annotated with different prompt versions for " + aspect +
                                   " (prompt hash " + JoinSet(hashes) + " vs " + JoinSet(it->second) +
                                   "); --allow-mixed merges them anyway");
  }
  return Status::Ok();
}

Result<MergeReport> MergeStores(const std::string& out, const std::vector<std::string>& inputs,
                                const MergeOptions& options) {
  if (inputs.empty()) return Status::InvalidArgument("merge needs at least one input store");
  MergeReport report;
  std::error_code ec;
  const bool out_exists = std::filesystem::exists(out, ec);
  StoreProfile out_before;
  out_before.path = out;
  if (out_exists) {
    DEMIAN_ASSIGN_OR_RETURN(out_before, ProfileStore(out));
  }
  for (const auto& in : inputs) {
    if (std::filesystem::exists(in, ec) && std::filesystem::exists(out, ec) &&
        std::filesystem::equivalent(in, out, ec))
      return Status::InvalidArgument("the output store " + out + " is also an input");
    DEMIAN_ASSIGN_OR_RETURN(auto p, ProfileStore(in));
    report.inputs.push_back(std::move(p));
  }
  if (!options.allow_mixed) {
    const StoreProfile* reference = Empty(out_before) ? nullptr : &out_before;
    for (const auto& p : report.inputs) {
      if (!reference) {
        if (!Empty(p)) reference = &p;
        continue;
      }
      DEMIAN_RETURN_IF_ERROR(CheckMergeable(*reference, p));
    }
  }
  DEMIAN_ASSIGN_OR_RETURN(auto st, Store::Open(out));
  for (const auto& in : inputs) DEMIAN_RETURN_IF_ERROR(st.MergeFrom(in));
  DEMIAN_ASSIGN_OR_RETURN(auto t, st.connection().Query("SELECT (SELECT count(*) FROM segments), "
                                                        "(SELECT count(*) FROM annotations)"));
  report.segments = t.Int(0, 0);
  report.annotations = t.Int(1, 0);
  int64_t sum_segments = out_before.segments, sum_annotations = out_before.annotations;
  for (const auto& p : report.inputs) {
    sum_segments += p.segments;
    sum_annotations += p.annotations;
  }
  report.overlapping_segments = sum_segments - report.segments;
  report.overlapping_annotations = sum_annotations - report.annotations;
  return report;
}

std::string MergeReportJson(const MergeReport& report) {
  nlohmann::json j = {{"segments", report.segments},
                      {"annotations", report.annotations},
                      {"overlapping_segments", report.overlapping_segments},
                      {"overlapping_annotations", report.overlapping_annotations}};
  j["inputs"] = nlohmann::json::array();
  for (const auto& p : report.inputs) {
    j["inputs"].push_back({{"store", p.path},
                           {"segments", p.segments},
                           {"annotations", p.annotations},
                           {"by_status", p.by_status},
                           {"datasets", p.datasets},
                           {"runs", p.runs}});
  }
  return j.dump();
}

}  // namespace demian::store
