// demian export — annotations out as JSONL, Parquet or a LeRobot dataset with language.
#include <CLI/CLI.hpp>

#include <cstdio>

#include "cli/command.h"
#include "export/export.h"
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
  CLI::App app{"Merge shard stores into one (upsert by segment and annotation key).", "demian merge"};
  std::string out;
  std::vector<std::string> inputs;
  app.add_option("out", out, "Merged store (created if absent)")->required();
  app.add_option("stores", inputs, "Shard stores")->required();
  DEMIAN_PARSE(app, argc, argv);
  auto st = demian::store::Store::Open(out);
  if (!st.ok()) return demian::cli::Fail("merge", st.status());
  for (const auto& in : inputs) {
    if (auto s = st->MergeFrom(in); !s.ok()) return demian::cli::Fail("merge", s);
  }
  auto segs = st->Segments();
  auto anns = st->Annotations();
  if (!segs.ok()) return demian::cli::Fail("merge", segs.status());
  if (!anns.ok()) return demian::cli::Fail("merge", anns.status());
  std::fprintf(stderr, "merge: %zu stores -> %s: %zu segments, %zu annotations\n", inputs.size(), out.c_str(),
               segs->size(), anns->size());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("export", "write annotations as jsonl, parquet or a LeRobot dataset with language", RunExport);
DEMIAN_COMMAND("merge", "merge shard stores into one", RunMerge);
