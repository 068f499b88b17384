// demian cost — tokens, FLOPs and dollars: estimated before a run, measured after one.
#include <CLI/CLI.hpp>

#include <cstdio>

#include <nlohmann/json.hpp>

#include "annotate/cost.h"
#include "cli/command.h"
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

// `demian cost --store S --json`: one object per (backend, model); flops/dollars null for a model
// not in the table (add it to presets/models.json).
nlohmann::json MeasuredToJson(const std::string& store, const demian::annotate::MeasuredCost& m) {
  nlohmann::json runs = nlohmann::json::array();
  for (const auto& run : m.runs) {
    const auto& t = run.totals;
    auto or_null = [](const auto& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
    runs.push_back({{"backend", t.backend}, {"model", t.model}, {"annotations", t.annotations},
                    {"segments", t.segments}, {"calls", t.calls}, {"tokens_in", t.tokens_in},
                    {"tokens_out", t.tokens_out}, {"ok", t.ok}, {"failed", t.failed},
                    {"tokens_cached", or_null(t.tokens_cached)}, {"flops", or_null(run.flops)},
                    {"dollars", or_null(run.dollars)}});
  }
  return {{"store", store}, {"runs", runs}, {"flops", m.flops}, {"dollars", m.dollars}};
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
    auto st = demian::store::Store::OpenReadOnly(store);
    if (!st.ok()) return demian::cli::Fail("cost", st.status());
    auto measured = demian::annotate::MeasureStore(*st, *table);
    if (!measured.ok()) return demian::cli::Fail("cost", measured.status());
    if (json) {
      std::printf("%s\n", MeasuredToJson(store, *measured).dump(2).c_str());
      return 0;
    }
    for (const auto& run : measured->runs) {
      const auto& t = run.totals;
      std::printf("%s / %s: %lld annotations (%lld ok, %lld failed) over %lld segments, tokens %lld in / %lld out",
                  t.backend.c_str(), t.model.c_str(), static_cast<long long>(t.annotations),
                  static_cast<long long>(t.ok), static_cast<long long>(t.failed), static_cast<long long>(t.segments),
                  static_cast<long long>(t.tokens_in), static_cast<long long>(t.tokens_out));
      if (t.tokens_cached) std::printf(" (%lld cached)", static_cast<long long>(*t.tokens_cached));
      if (!run.flops) std::printf(", FLOPs unknown (model not in the table)\n");
      else std::printf(", %s FLOPs, %s\n", FormatSci(*run.flops).c_str(), FormatDollars(*run.dollars).c_str());
    }
    std::printf("total: %s FLOPs, %s\n", FormatSci(measured->flops).c_str(), FormatDollars(measured->dollars).c_str());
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
      auto shape = demian::annotate::MeasureDataset(dataset, strategy, open);
      if (!shape.ok()) return demian::cli::Fail("cost", shape.status());
      if (shape->width > 0 && app.count("--width") == 0 && app.count("--height") == 0) {
        width = shape->width;
        height = shape->height;
      }
      segments = shape->segments;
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
