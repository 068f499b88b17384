// demian export — annotations out as JSONL, Parquet or a LeRobot dataset with language.
#include <CLI/CLI.hpp>

#include <cstdio>

#include "cli/command.h"
#include "export/export.h"
#include "store/merge.h"
#include "store/store.h"

namespace {

int RunExport(int argc, char** argv) {
  CLI::App app{"Write a store's annotations as JSONL/Parquet (one record per segment) or as a LeRobot\n"
               "dataset whose data parquet gains a language_persistent column.",
               "demian export"};
  demian::exporter::ExportOptions o;
  app.add_option("store", o.store, "Annotation store (DuckDB file)")->required();
  app.add_option("--format", o.format, "jsonl | parquet | lerobot")->check(CLI::IsMember({"jsonl", "parquet", "lerobot"}));
  app.add_option("--out", o.out, "Output file (jsonl, parquet) or directory (lerobot)")->required();
  app.add_option("--backend", o.backend, "Only annotations of this backend");
  app.add_option("--model", o.model, "Only annotations of this model");
  app.add_option("--dataset", o.dataset, "lerobot: source dataset (default: the one recorded in the store)");
  DEMIAN_PARSE(app, argc, argv);
  auto s = demian::exporter::Export(o);
  if (!s.ok()) return demian::cli::Fail("export", s.status());
  std::fprintf(stderr, "export: %lld segments, %lld annotations -> %s\n", static_cast<long long>(s->segments),
               static_cast<long long>(s->annotations), o.out.c_str());
  std::printf("%s\n", o.out.c_str());
  return 0;
}

int RunMerge(int argc, char** argv) {
  CLI::App app{"Merge shard stores into one (upsert by segment and annotation key). Refuses stores of\n"
               "different datasets, backends/models or prompt versions unless --allow-mixed.",
               "demian merge"};
  std::string out;
  std::vector<std::string> inputs;
  demian::store::MergeOptions o;
  app.add_option("out", out, "Merged store (created if absent)")->required();
  app.add_option("stores", inputs, "Shard stores")->required();
  app.add_flag("--allow-mixed", o.allow_mixed,
               "Merge stores of different datasets, backends/models or prompt versions anyway");
  DEMIAN_PARSE(app, argc, argv);
  auto report = demian::store::MergeStores(out, inputs, o);
  if (!report.ok()) return demian::cli::Fail("merge", report.status());
  for (const auto& p : report->inputs) {
    std::string statuses;
    for (const auto& [status, n] : p.by_status)
      statuses += (statuses.empty() ? "" : ", ") + std::to_string(n) + " " + status;
    std::fprintf(stderr, "merge: %s: %lld segments, %lld annotations%s%s%s\n", p.path.c_str(),
                 static_cast<long long>(p.segments), static_cast<long long>(p.annotations),
                 statuses.empty() ? "" : " (", statuses.c_str(), statuses.empty() ? "" : ")");
  }
  std::fprintf(stderr, "merge: %zu stores -> %s: %lld segments, %lld annotations", inputs.size(), out.c_str(),
               static_cast<long long>(report->segments), static_cast<long long>(report->annotations));
  if (report->overlapping_segments > 0 || report->overlapping_annotations > 0)
    std::fprintf(stderr, " (%lld segments and %lld annotations were in more than one store)",
                 static_cast<long long>(report->overlapping_segments),
                 static_cast<long long>(report->overlapping_annotations));
  std::fprintf(stderr, "\n");
  std::printf("%s\n", demian::store::MergeReportJson(*report).c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("export", "write annotations as jsonl, parquet or a LeRobot dataset with language", RunExport);
DEMIAN_COMMAND("merge", "merge shard stores into one", RunMerge);
