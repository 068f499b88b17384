// store_source.h — the instruction sources over an annotation store: the instruct module's
// retrieval instructor (instruct/instructor.h), built when the source is made.
//
//   embedded      the reward-weighted aspect, and the nearest segment's caption of it
//                 (options.store_path and the reward table options.rewards_path)
//   fixed:ASPECT  the store's caption of ASPECT for the task ("fixed-aspect GT injection")
//   random        a uniformly random aspect per question (per episode), drawn from options.seed
//                 in the order questions arrive and logged, so a run can be audited
//
// Ownership and threads: as every InstructionSource (serve/instructor.h); answers are computed
// and delivered on the source's one worker thread. At most 4096 questions wait at once; more are
// answered at once with Unavailable.
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "serve/instructor.h"

namespace demian::serve {

// `kind` is "embedded", "fixed" or "random"; `aspect` the ASPECT of fixed:ASPECT ("" otherwise).
// Errors: InvalidArgument for another kind, an ASPECT that is not one of the four, a missing
// options.store_path (or options.rewards_path for embedded); those of loading the reward table
// and building the retrieval index (NotFound, Corrupt, Locked).
Result<std::unique_ptr<InstructionSource>> MakeStoreSource(const std::string& kind, const std::string& aspect,
                                                           const InstructionSourceOptions& options);

}  // namespace demian::serve
