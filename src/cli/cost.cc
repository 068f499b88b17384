// demian cost — tokens, FLOPs and dollars: estimated before a run, measured after one.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "annotate/cost.h"
#include "cli/command.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"
#include "segment/segment.h"
#include "sql/duck.h"
#include "store/store.h"

namespace {

using demian::annotate::CostEstimate;
using demian::annotate::FormatDollars;
using demian::annotate::FormatSci;

nlohmann::json ToJson(const CostEstimate& e, int64_t segments, int aspects) {
  return {{"model", e.model}, {"segments", segments}, {"aspects", aspects}, {"calls", e.calls},
          {"tokens_in_per_call", e.tokens_in_per_call}, {"tokens_out_per_call", e.tokens_out_per_call},
          {"tokens_in", e.tokens_in}, {"tokens_out", e.tokens_out}, {"flops_per_call", e.flops_per_call},
          {"flops", e.flops}, {"flops_per_aspect", aspects > 0 ? e.flops / aspects : e.flops},
          {"dollars", e.dollars}, {"dollars_per_aspect", aspects > 0 ? e.dollars / aspects : e.dollars},
          {"flops_known", e.flops_known}};
}

void PrintHuman(const CostEstimate& e, int64_t segments, int aspects, const char* what) {
  std::printf("%s: %s, %lld segments x %d aspect(s) = %lld calls\n", what, e.model.c_str(),
              static_cast<long long>(segments), aspects, static_cast<long long>(e.calls));
  std::printf("  tokens per call   %lld in + %lld out\n", static_cast<long long>(e.tokens_in_per_call),
              static_cast<long long>(e.tokens_out_per_call));
  std::printf("  tokens total      %lld in + %lld out\n", static_cast<long long>(e.tokens_in),
              static_cast<long long>(e.tokens_out));
  std::printf("  FLOPs per call    %s\n", FormatSci(e.flops_per_call).c_str());
  std::printf("  FLOPs per aspect  %s\n", FormatSci(aspects > 0 ? e.flops / aspects : e.flops).c_str());
  std::printf("  FLOPs total       %s\n", FormatSci(e.flops).c_str());
  std::printf("  dollars per aspect %s\n", FormatDollars(aspects > 0 ? e.dollars / aspects : e.dollars).c_str());
  std::printf("  dollars total     %s\n", FormatDollars(e.dollars).c_str());
}

int RunCost(int argc, char** argv) {
  CLI::App app{"Estimate tokens, FLOPs (2 * P_active * tokens) and dollars of an annotation run, or\n"
               "measure them from a store after one.",
               "demian cost"};
  std::string preset, model = "qwen3-vl-30b-a3b", models_file, store, dataset, strategy = "labels";
  int64_t segments = -1, tokens_out = 150, text_tokens = 400;
  int frames = 10, width = 256, height = 256, aspects = 4;
  bool json = false;
  app.add_option("--preset", preset, "Named preset from the model table (paper = the seed's figures)");
  app.add_option("--segments", segments, "Number of segments (clips)");
  app.add_option("--dataset", dataset, "Count segments (and frame size) from this dataset instead");
  demian::dataset::OpenOptions open;
  app.add_option("--state-key", open.state_key, "With --dataset: LeRobot feature read as the state (default: detected)");
  app.add_option("--action-key", open.action_key, "With --dataset: LeRobot feature read as the action (default: detected)");
  app.add_option("--strategy", strategy, "Segmentation used with --dataset")->check(CLI::IsMember({"episode", "labels", "gripper"}));
  app.add_option("--frames", frames, "Frames per call")->check(CLI::Range(1, 64));
  app.add_option("--width", width, "Frame width in pixels")->check(CLI::Range(1, 8192));
  app.add_option("--height", height, "Frame height in pixels")->check(CLI::Range(1, 8192));
  app.add_option("--text-tokens", text_tokens, "Prompt text tokens per call (system + context + instruction)");
  app.add_option("--tokens-out", tokens_out, "Output tokens per call");
  app.add_option("--model", model, "Model name or alias in the model table");
  app.add_option("--aspects", aspects, "Aspects (calls per segment)")->check(CLI::Range(1, 4));
  app.add_option("--models", models_file, "Model/price table (default presets/models.json)");
  app.add_option("--store", store, "Measured totals from an annotation store");
  app.add_flag("--json", json, "JSON on stdout");
  DEMIAN_PARSE(app, argc, argv);

  auto table = demian::annotate::LoadModelTable(models_file);
  if (!table.ok()) return demian::cli::Fail("cost", table.status());

  if (!store.empty()) {
    // Read-only, so it works beside a viewer or a second reader.
    auto con = demian::sql::Connection::Open(":memory:");
    if (!con.ok()) return demian::cli::Fail("cost", con.status());
    if (!std::filesystem::exists(store))
      return demian::cli::Fail("cost", demian::Status::NotFound("store not found: " + store));
    if (auto s = con->Execute("ATTACH " + demian::sql::Quote(store) + " AS st (READ_ONLY)"); !s.ok())
      return demian::cli::Fail("cost", demian::Status::Corrupt("cannot read store " + store + ": " + s.message()));
    if (auto s = con->Execute("USE st"); !s.ok()) return demian::cli::Fail("cost", s);
    auto t = con->Query(
        "SELECT backend, model, count(*) AS annotations, count(DISTINCT segment_id) AS segments, "
        "sum(CASE WHEN attempts > 0 AND tokens_in + tokens_out > 0 THEN 1 ELSE 0 END) AS calls, "
        "COALESCE(sum(tokens_in), 0), COALESCE(sum(tokens_out), 0), sum(tokens_cached), "
        "sum(CASE WHEN status = 'ok' THEN 1 ELSE 0 END), sum(CASE WHEN status = 'failed' THEN 1 ELSE 0 END) "
        "FROM annotations GROUP BY backend, model ORDER BY backend, model");
    if (!t.ok()) return demian::cli::Fail("cost", t.status());
    nlohmann::json out = nlohmann::json::array();
    double total_flops = 0, total_dollars = 0;
    for (size_t r = 0; r < t->rows(); ++r) {
      const std::string m = t->String(1, r);
      const auto* info = table->Find(m);
      int64_t tin = t->Int(5, r), tout = t->Int(6, r);
      nlohmann::json row = {{"backend", t->String(0, r)}, {"model", m}, {"annotations", t->Int(2, r)},
                            {"segments", t->Int(3, r)}, {"calls", t->Int(4, r)}, {"tokens_in", tin},
                            {"tokens_out", tout}, {"ok", t->Int(8, r)}, {"failed", t->Int(9, r)}};
      row["tokens_cached"] = t->IsNull(7, r) ? nlohmann::json(nullptr) : nlohmann::json(t->Int(7, r));
      if (info) {
        auto e = demian::annotate::EstimateCalls(*info, 1, tin, tout);
        row["flops"] = e.flops;
        row["dollars"] = e.dollars;
        total_flops += e.flops;
        total_dollars += e.dollars;
      } else {
        row["flops"] = nullptr;  // unknown model: add it to presets/models.json
        row["dollars"] = nullptr;
      }
      out.push_back(row);
    }
    if (json) {
      std::printf("%s\n", nlohmann::json({{"store", store}, {"runs", out}, {"flops", total_flops},
                                          {"dollars", total_dollars}}).dump(2).c_str());
    } else {
      for (const auto& row : out) {
        std::printf("%s / %s: %lld annotations (%lld ok, %lld failed) over %lld segments, tokens %lld in / %lld out",
                    row["backend"].get<std::string>().c_str(), row["model"].get<std::string>().c_str(),
                    static_cast<long long>(row["annotations"].get<int64_t>()),
                    static_cast<long long>(row["ok"].get<int64_t>()), static_cast<long long>(row["failed"].get<int64_t>()),
                    static_cast<long long>(row["segments"].get<int64_t>()),
                    static_cast<long long>(row["tokens_in"].get<int64_t>()),
                    static_cast<long long>(row["tokens_out"].get<int64_t>()));
        if (!row["tokens_cached"].is_null())
          std::printf(" (%lld cached)", static_cast<long long>(row["tokens_cached"].get<int64_t>()));
        if (row["flops"].is_null()) std::printf(", FLOPs unknown (model not in the table)\n");
        else std::printf(", %s FLOPs, %s\n", FormatSci(row["flops"].get<double>()).c_str(),
                         FormatDollars(row["dollars"].get<double>()).c_str());
      }
      std::printf("total: %s FLOPs, %s\n", FormatSci(total_flops).c_str(), FormatDollars(total_dollars).c_str());
    }
    return 0;
  }

  int64_t in_per_call = 0;
  const demian::annotate::ModelInfo* info = nullptr;
  if (!preset.empty()) {
    auto it = table->presets.find(preset);
    if (it == table->presets.end())
      return demian::cli::Fail("cost", demian::Status::InvalidArgument("no preset '" + preset + "' in the model table"));
    const auto& p = it->second;
    info = table->Find(p.model);
    if (!info) return demian::cli::Fail("cost", demian::Status::InvalidArgument("preset model '" + p.model + "' unknown"));
    in_per_call = p.tokens_in_per_call;
    tokens_out = p.tokens_out_per_call;
    if (segments < 0) segments = p.segments;
    if (app.count("--aspects") == 0) aspects = p.aspects;
  } else {
    info = table->Find(model);
    if (!info)
      return demian::cli::Fail("cost", demian::Status::InvalidArgument("model '" + model +
                                                                       "' is not in the model table; add it to presets/models.json"));
    if (!dataset.empty()) {
      auto ds = demian::dataset::Dataset::Open(dataset, open);
      if (!ds.ok()) return demian::cli::Fail("cost", ds.status());
      for (const auto& c : (*ds)->info().cameras)
        if (c.present && app.count("--width") == 0 && app.count("--height") == 0) {
          width = c.width;
          height = c.height;
          break;
        }
      auto emb = demian::dataset::ResolveEmbodiment((*ds)->info(), "");
      auto st = demian::segment::ParseStrategy(strategy);
      if (!emb.ok()) return demian::cli::Fail("cost", emb.status());
      auto segs = demian::segment::SegmentDataset(**ds, *st, *emb);
      if (!segs.ok()) return demian::cli::Fail("cost", segs.status());
      segments = static_cast<int64_t>(segs->size());
    }
    if (segments < 0)
      return demian::cli::Fail("cost", demian::Status::InvalidArgument("give --segments N, --dataset D or --preset NAME"));
    in_per_call = frames * demian::annotate::ImageTokens(*info, width, height) + text_tokens;
  }
  auto e = demian::annotate::EstimateCalls(*info, segments * aspects, in_per_call, tokens_out);
  if (json) std::printf("%s\n", ToJson(e, segments, aspects).dump(2).c_str());
  else PrintHuman(e, segments, aspects, preset.empty() ? "estimate" : ("preset " + preset).c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("cost", "estimate tokens, FLOPs and dollars before a run; totals after one", RunCost);
