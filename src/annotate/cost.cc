#include "annotate/cost.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "common/paths.h"
#include "common/text.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"
#include "segment/segment.h"

namespace demian::annotate {

const ModelInfo* ModelTable::Find(const std::string& name) const {
  std::string key = Lower(name);
  for (const auto& [n, m] : models)
    if (Lower(n) == key) return &m;
  for (const auto& [alias, canonical] : aliases)
    if (Lower(alias) == key) {
      auto it = models.find(canonical);
      return it == models.end() ? nullptr : &it->second;
    }
  return nullptr;
}

Result<ModelTable> LoadModelTable(const std::string& path_in) {
  std::string path = path_in.empty() ? DataDir() + "/presets/models.json" : path_in;
  std::ifstream f(path);
  if (!f) return Status::NotFound("model table not found: " + path);
  ModelTable t;
  try {
    nlohmann::json j = nlohmann::json::parse(f);
    for (const auto& [name, m] : j.at("models").items()) {
      ModelInfo info;
      info.name = name;
      info.active_params = m.at("active_params").get<double>();
      info.image_patch_pixels = m.value("image_patch_pixels", 32);
      info.image_extra_tokens = m.value("image_extra_tokens", 2);
      info.price_in_per_m = m.value("price_in_per_m", 0.0);
      info.price_out_per_m = m.value("price_out_per_m", 0.0);
      if (info.image_patch_pixels <= 0) return Status::Corrupt(path + ": model " + name + ": image_patch_pixels must be > 0");
      t.models[name] = info;
      if (m.contains("aliases"))
        for (const auto& a : m["aliases"]) t.aliases[a.get<std::string>()] = name;
    }
    if (j.contains("presets")) {
      for (const auto& [name, p] : j["presets"].items()) {
        CostPreset cp;
        cp.model = p.at("model").get<std::string>();
        cp.tokens_in_per_call = p.at("tokens_in_per_call").get<int64_t>();
        cp.tokens_out_per_call = p.at("tokens_out_per_call").get<int64_t>();
        cp.segments = p.at("segments").get<int64_t>();
        cp.aspects = p.value("aspects", 1);
        t.presets[name] = cp;
      }
    }
  } catch (const std::exception& e) {
    return Status::Corrupt(path + ": " + e.what());
  }
  return t;
}

int64_t ImageTokens(const ModelInfo& m, int width, int height) {
  int64_t p = m.image_patch_pixels;
  return ((width + p - 1) / p) * ((height + p - 1) / p) + m.image_extra_tokens;
}

CostEstimate EstimateCalls(const ModelInfo& m, int64_t calls, int64_t in_per_call, int64_t out_per_call) {
  CostEstimate e;
  e.model = m.name;
  e.calls = calls;
  e.tokens_in_per_call = in_per_call;
  e.tokens_out_per_call = out_per_call;
  e.tokens_in = calls * in_per_call;
  e.tokens_out = calls * out_per_call;
  e.flops_per_call = 2.0 * m.active_params * static_cast<double>(in_per_call + out_per_call);
  e.flops = e.flops_per_call * static_cast<double>(calls);
  e.dollars = static_cast<double>(e.tokens_in) * m.price_in_per_m / 1e6 +
              static_cast<double>(e.tokens_out) * m.price_out_per_m / 1e6;
  return e;
}

Result<DatasetShape> MeasureDataset(const std::string& dataset_path, const std::string& strategy,
                                    const dataset::OpenOptions& open) {
  DEMIAN_ASSIGN_OR_RETURN(auto st, segment::ParseStrategy(strategy));
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(dataset_path, open));
  DatasetShape shape;
  for (const auto& c : ds->info().cameras)
    if (c.present) {
      shape.width = c.width;
      shape.height = c.height;
      break;
    }
  DEMIAN_ASSIGN_OR_RETURN(auto emb, dataset::ResolveEmbodiment(ds->info(), ""));
  DEMIAN_ASSIGN_OR_RETURN(auto segs, segment::SegmentDataset(*ds, st, emb));
  shape.segments = static_cast<int64_t>(segs.size());
  return shape;
}

Result<MeasuredCost> MeasureStore(const store::Store& store, const ModelTable& table) {
  DEMIAN_ASSIGN_OR_RETURN(auto totals, store.TokenTotals());
  MeasuredCost out;
  for (auto& t : totals) {
    MeasuredRun run;
    if (const ModelInfo* info = table.Find(t.model)) {
      auto e = EstimateCalls(*info, 1, t.tokens_in, t.tokens_out);
      run.flops = e.flops;
      run.dollars = e.dollars;
      out.flops += e.flops;
      out.dollars += e.dollars;
    }
    run.totals = std::move(t);
    out.runs.push_back(std::move(run));
  }
  return out;
}

std::string FormatSci(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1e", v);
  return buf;
}

std::string FormatDollars(double v) {
  char buf[32];
  if (v >= 1e6) std::snprintf(buf, sizeof buf, "$%.1fM", v / 1e6);
  else if (v >= 1e3) std::snprintf(buf, sizeof buf, "$%.1fK", v / 1e3);
  else std::snprintf(buf, sizeof buf, "$%.2f", v);
  return buf;
}

}  // namespace demian::annotate
