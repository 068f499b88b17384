// molmobot_fuzz — libFuzzer target for the MolmoBot row/obs_scene parsing
// (dataset/molmobot_parse.h): the JSON-in-uint8 bytes of a trajectories file are untrusted and
// must never crash, hang or leak. The input is used as one NUL-padded row (lenient JSON with
// Infinity/NaN), as a dict row flattened against its own layout and against a fixed one, as an
// obs_scene, and as a sequence of phase ids. Invariants: a layout's width equals the names it
// gives; a row always flattens against its own layout and against any layout it merged into;
// phase spans are contiguous and cover the frames asked for.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>
#include <vector>

#include "dataset/molmobot_parse.h"

namespace molmobot = demian::dataset::molmobot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string_view bytes(reinterpret_cast<const char*>(data), size);
  auto row = molmobot::ParseLenientJson(molmobot::TrimNul(bytes));
  if (row.ok()) {
    auto layout = molmobot::LayoutOf(*row);
    if (layout.ok()) {
      if (static_cast<size_t>(layout->width()) != layout->Names("x").size()) std::abort();
      std::vector<double> out(static_cast<size_t>(layout->width()) + 1);
      if (!molmobot::Flatten(*row, *layout, out.data()).ok()) std::abort();
    }
    molmobot::VectorLayout merged{{{"arm", 7}}};
    if (molmobot::MergeLayout(*row, &merged).ok()) {
      std::vector<double> out(static_cast<size_t>(merged.width()));
      std::vector<bool> present;
      // A row that merged into a layout always flattens against it.
      if (!molmobot::FlattenPresent(*row, merged, out.data(), &present).ok()) std::abort();
      if (present.size() != merged.groups.size()) std::abort();
    }
    static const molmobot::VectorLayout kFixed{{{"arm", 7}, {"gripper", 1}}};
    std::vector<double> fixed(8);
    (void)molmobot::Flatten(*row, kFixed, fixed.data());
    molmobot::SceneInfo scene = molmobot::ParseObsScene(*row);
    for (const auto& [id, name] : scene.phases) (void)molmobot::PhaseName(id, scene.phases);
    for (const auto& o : scene.objects) {
      if (o.empty()) std::abort();
    }
    (void)molmobot::FpsFromPolicyDt(scene.policy_dt_ms);
  }
  (void)molmobot::ReadableObjectName(std::string(bytes.substr(0, 256)));
  std::vector<int64_t> ids;
  for (size_t i = 0; i + 1 < size && ids.size() < 512; i += 2) ids.push_back(static_cast<int8_t>(data[i]) % 12);
  const int64_t frames = size > 0 ? data[0] % 600 : 0;
  auto spans = molmobot::PhaseSpans(ids, frames, {});
  int64_t at = 0;
  for (const auto& s : spans) {
    if (s.from != at || s.to <= s.from || s.label.empty()) std::abort();
    at = s.to;
  }
  if (at != std::min<int64_t>(frames, static_cast<int64_t>(ids.size()))) std::abort();
  return 0;
}
