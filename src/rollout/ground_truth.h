// ground_truth.h — "ground-truth injection" for `demian eval --condition fixed:ASPECT`: the
// annotation a perfect annotator would give for the evaluation episode itself.
//
// The scripted expert is run privately (no rendering, no policy) on the episode's layout; its
// recorded state/action columns, the episode metadata (sample::EpisodeMetaJson) and the sample
// embodiment preset (presets/embodiments/demian_sample.json) go through the kinematic backend
// (backend/kinematic.h) as one whole-episode segment, exactly as `demian annotate` would annotate
// a `demian sample` episode. The policy then sees "task + annotation".
//
// Ownership: GroundTruth owns the backend and the preset; Annotate borrows the simulator, which
// it resets (the caller resets it again for the real episode).
// Thread-safety: one GroundTruth per worker thread.
// Errors: NotFound when the preset is missing; Unavailable/Internal from the backend, naming the
// aspect; an aspect the backend cannot say (unavailable) is an InvalidArgument naming why.
#pragma once

#include <memory>
#include <string>

#include "backend/backend.h"
#include "common/status.h"
#include "dataset/embodiment.h"
#include "sample/sim.h"
#include "sample/tasks.h"

namespace demian::rollout {

class GroundTruth {
 public:
  static Result<GroundTruth> Create();
  // The `aspect` annotation of the expert's run of `task` (suite index `task_index`) in `layout`.
  Result<std::string> Annotate(sample::Simulator& sim, const sample::AtomicTask& task, int task_index,
                               const sample::Layout& layout, int fps, const std::string& aspect);

 private:
  std::unique_ptr<backend::Backend> backend_;
  dataset::Embodiment embodiment_;
};

}  // namespace demian::rollout
