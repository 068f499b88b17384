// `demian frontier CURVES [--charge-annotation FLOPS | --store S] [--svg FILE] [--json]`:
// where the annotated run, with annotation FLOPs charged, first matches the baseline's best
// (see results/frontier.h).
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "cli/command.h"
#include "common/file.h"
#include "common/paths.h"
#include "results/frontier.h"
#include "results/svg.h"

namespace demian::cli {
namespace {

int RunFrontier(int argc, char** argv) {
  CLI::App app{"Compute-performance frontier with annotation FLOPs charged to the annotated run"};
  std::string curves_path, charge_text, store_path, models_path, svg_path, annotated, baseline = "baseline",
                                                                                    units = "fraction";
  bool json = false;
  app.add_option("CURVES", curves_path, "points (condition, training_flops, success) as CSV or JSONL")->required();
  auto* charge = app.add_option("--charge-annotation", charge_text, "annotation FLOPs to add to the annotated curve, e.g. 5e19");
  auto* store = app.add_option("--store", store_path,
                               "measure annotation FLOPs from an annotation store: 2 * active_params * (tokens_in + tokens_out)");
  charge->excludes(store);
  app.add_option("--models", models_path, "model table with active_params (default <data>/presets/models.json)");
  app.add_option("--svg", svg_path, "write the plot (log-x) to this SVG file");
  app.add_option("--annotated", annotated, "the annotated condition (when CURVES has more than two)");
  app.add_option("--baseline", baseline, "the baseline condition");
  app.add_option("--units", units, "unit of success values")->check(CLI::IsMember({"fraction", "percent"}));
  app.add_flag("--json", json, "print JSON instead of a sentence");
  DEMIAN_PARSE(app, argc, argv);

  results::FrontierOptions options;
  options.annotated = annotated;
  options.baseline = baseline;
  if (!charge_text.empty()) {
    char* end = nullptr;
    double v = std::strtod(charge_text.c_str(), &end);
    if (end == charge_text.c_str() || *end != '\0' || !(v >= 0) || !std::isfinite(v))
      return Fail("frontier", Status::InvalidArgument("--charge-annotation: '" + charge_text + "' is not a non-negative number of FLOPs"));
    options.annotation_flops = v;
  }
  if (!store_path.empty()) {
    if (models_path.empty()) models_path = (std::filesystem::path(DataDir()) / "presets" / "models.json").string();
    auto measured = results::AnnotationFlopsFromStore(store_path, models_path);
    if (!measured.ok()) return Fail("frontier", measured.status());
    for (const auto& m : measured->models)
      std::fprintf(stderr, "demian frontier: %s: %lld calls, %lld in + %lld out tokens x 2 x %.3g params = %.3g FLOPs\n",
                   m.model.c_str(), static_cast<long long>(m.calls), static_cast<long long>(m.tokens_in),
                   static_cast<long long>(m.tokens_out), m.active_params, m.flops);
    options.annotation_flops = measured->flops;
  }
  auto curves = results::LoadCurves(curves_path, units == "percent" ? results::Units::kPercent : results::Units::kFraction);
  if (!curves.ok()) return Fail("frontier", curves.status());
  auto result = results::ComputeFrontier(*curves, options);
  if (!result.ok()) return Fail("frontier", result.status().WithContext(curves_path));
  if (!svg_path.empty()) {
    if (Status s = WriteFileAtomically(svg_path, results::FrontierSvg(*result)); !s.ok()) return Fail("frontier", s);
  }
  if (json) {
    std::printf("%s\n", results::FrontierToJson(*result).dump(2).c_str());
  } else {
    std::printf("%s\n", results::FrontierSummary(*result).c_str());
  }
  return 0;
}

}  // namespace

DEMIAN_COMMAND("frontier", "compute-performance frontier with annotation FLOPs charged", RunFrontier);

}  // namespace demian::cli
