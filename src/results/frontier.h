// frontier.h — compute–performance curves with annotation FLOPs charged to the annotated run.
//
// The seed's RQ4 claim has the shape "the annotated policy matches the no-annotation baseline
// with ~62% less compute, saving ~1.3e20 FLOPs", where the annotated run's x-axis includes the
// FLOPs spent generating the annotations. ComputeFrontier reproduces that statement from two
// curves of (training FLOPs, success) points:
//
//   1. charge: every annotated point moves right by the annotation FLOPs A;
//   2. target: the baseline's best success s*, reached first at compute C_b (its earliest point
//      with success s*);
//   3. match: the smallest compute C_a at which the charged annotated curve reaches s*. Curves are
//      piecewise linear in log10(FLOPs) between measured points (the axis they are plotted on),
//      so inside a segment [x0, x1] with s0 < s* <= s1:  log C_a = log x0 + t (log x1 - log x0),
//      t = (s* - s0) / (s1 - s0). Before the first point nothing is assumed: if the first
//      charged point already reaches s*, C_a is that point.
//   4. saving = C_b - C_a FLOPs, and (C_b - C_a) / C_b as a percentage (negative when the
//      annotated run needs more compute).
//
// Annotation FLOPs come from the user (--charge-annotation) or from an annotation store via the
// cost model FLOPs = 2 * P_active * (tokens_in + tokens_out), summed per model with P_active from
// a model table (presets/models.json: {"models": {name: {"active_params": 3e9, ...}}}).
//
// CURVES file (CSV or JSONL, as in results.h): condition, training_flops (or flops), success (or
// sr). The condition "baseline" is the baseline; exactly one other condition is the annotated run
// unless FrontierOptions::annotated names it.
//
// Thread-safety: pure functions. Errors: InvalidArgument for malformed curves (non-positive
// FLOPs, success outside [0,1], a missing curve), NotFound for files, Corrupt for bad stores.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "results/results.h"

namespace demian::results {

struct CurvePoint {
  double flops = 0;
  double success = 0;
};

struct Curve {
  std::string condition;
  std::vector<CurvePoint> points;  // ascending flops
};

struct Curves {
  std::vector<Curve> curves;  // file order
};

Result<Curves> LoadCurves(const std::string& path, Units units = Units::kFraction);
Result<Curves> ParseCurvesCsv(std::string_view text, std::string_view name, Units units = Units::kFraction);

struct FrontierOptions {
  double annotation_flops = 0;  // charged to the annotated curve
  std::string baseline = "baseline";
  std::string annotated;  // "" = the only other condition
};

struct FrontierResult {
  Curve baseline;
  Curve annotated;  // charged
  double annotation_flops = 0;
  double baseline_best = 0;
  double baseline_best_flops = 0;
  bool matched = false;
  double match_flops = 0;  // total (charged) compute of the annotated run at the match
  double saving_flops = 0;
  double saving_percent = 0;
  double annotated_best = 0;
  double annotated_best_flops = 0;
};

Result<FrontierResult> ComputeFrontier(const Curves& curves, const FrontierOptions& options);
nlohmann::json FrontierToJson(const FrontierResult& r);
// "annotated matches the baseline's best (.40 at 2.1e20 FLOPs) at 8.0e19 FLOPs incl. 5.0e19 of
// annotation: 62% less compute, saving 1.3e20 FLOPs".
std::string FrontierSummary(const FrontierResult& r);

// FLOPs of one VLM call: 2 * active_params * (tokens_in + tokens_out).
double CallFlops(double active_params, double tokens_in, double tokens_out);

struct StoreFlops {
  double flops = 0;
  struct PerModel {
    std::string model;
    int64_t calls = 0;
    int64_t tokens_in = 0;
    int64_t tokens_out = 0;
    double active_params = 0;
    double flops = 0;
  };
  std::vector<PerModel> models;
};

// Sums the annotation FLOPs recorded in an annotation store (opened read-only, so it works while
// `demian annotate` is not running on it; kLocked while it is), per model over every backend,
// with active parameters from the model table at `models_json` (annotate::LoadModelTable; "" =
// presets/models.json). Models that spent no tokens are left out; a model not in the table is
// InvalidArgument naming it and the file.
Result<StoreFlops> AnnotationFlopsFromStore(const std::string& store_path, const std::string& models_json);

}  // namespace demian::results
