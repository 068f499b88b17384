// cost.h — tokens, FLOPs and dollars of an annotation run, estimated before and measured after.
//
// FLOPs per call = 2 * P_active * (X_in + X_out) (the seed's appendix). Input tokens are
// estimated from the model's image rule (ceil(w/patch) * ceil(h/patch) + extra tokens per frame:
// Qwen3-VL spends one token per 32x32 pixels, so a 256x256 frame is 64 + 2 tokens) plus the
// text tokens of the prompt. Model parameters and prices come from presets/models.json.
// Thread-safety: value types and pure functions.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "dataset/dataset.h"
#include "store/store.h"

namespace demian::annotate {

struct ModelInfo {
  std::string name;
  double active_params = 0;
  int image_patch_pixels = 32;
  int image_extra_tokens = 2;
  double price_in_per_m = 0;   // dollars per million input tokens
  double price_out_per_m = 0;
};

struct CostPreset {
  std::string model;
  int64_t tokens_in_per_call = 0;
  int64_t tokens_out_per_call = 0;
  int64_t segments = 0;
  int aspects = 1;
};

struct ModelTable {
  std::map<std::string, ModelInfo> models;    // canonical name -> info
  std::map<std::string, std::string> aliases; // alias -> canonical name
  std::map<std::string, CostPreset> presets;

  // Case-insensitive lookup by name or alias; nullptr when unknown.
  const ModelInfo* Find(const std::string& name) const;
};

// Loads presets/models.json (or `path`). kNotFound / kCorrupt name the file.
Result<ModelTable> LoadModelTable(const std::string& path = "");

struct CostEstimate {
  std::string model;
  int64_t calls = 0;
  int64_t tokens_in = 0;
  int64_t tokens_out = 0;
  int64_t tokens_in_per_call = 0;
  int64_t tokens_out_per_call = 0;
  double flops_per_call = 0;
  double flops = 0;
  double dollars = 0;
  bool flops_known = true;  // false when the model's active parameter count is unknown
};

// Input tokens one frame of width x height costs under `m`'s image rule.
int64_t ImageTokens(const ModelInfo& m, int width, int height);

// Totals for `calls` calls of tokens_in/out each.
CostEstimate EstimateCalls(const ModelInfo& m, int64_t calls, int64_t tokens_in_per_call, int64_t tokens_out_per_call);

// What an estimate needs from a dataset: its segment count under `strategy` (episode | labels |
// gripper, with the dataset's resolved embodiment) and the first present camera's frame size
// (0 x 0 when it has none). Errors: the dataset's, the embodiment's, kInvalidArgument for an
// unknown strategy.
struct DatasetShape {
  int64_t segments = 0;
  int width = 0, height = 0;
};
Result<DatasetShape> MeasureDataset(const std::string& dataset_path, const std::string& strategy,
                                    const dataset::OpenOptions& open = {});

// What a finished run spent, from a store: per (backend, model), the store's token totals and,
// when the model is in the table, FLOPs and dollars (EstimateCalls over the measured tokens).
struct MeasuredRun {
  store::RunTotals totals;
  std::optional<double> flops;    // nullopt: the model is not in the table
  std::optional<double> dollars;
};
struct MeasuredCost {
  std::vector<MeasuredRun> runs;
  double flops = 0;    // over the runs whose model is known
  double dollars = 0;
};

// Totals of `store` (store::Store::TokenTotals) priced with `table`. Errors: the store's.
Result<MeasuredCost> MeasureStore(const store::Store& store, const ModelTable& table);

// "5.0e+13" style scientific text with two significant digits, and "$1.1K" style dollars.
std::string FormatSci(double v);
std::string FormatDollars(double v);

}  // namespace demian::annotate
