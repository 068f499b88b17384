// store_source.h — the instruction sources over an annotation store: the instruct module's
// retrieval instructor (instruct/instructor.h), built when the source is made.
//
//   embedded      the reward-weighted aspect, and the nearest segment's caption of it
//                 (options.store_path and the reward table options.rewards_path)
//   fixed:ASPECT  the store's caption of ASPECT for the task ("fixed-aspect GT injection")
//   random        a uniformly random aspect per question (per episode), drawn from options.seed
//                 in the order questions arrive and logged, so a run can be audited
//
// Asked for a phase of a composite task (InstructorInput::phase >= 0, `demian serve --composite
// dynamic-instructor`), whose answer replaces the prompt, each answers the phase's atomic
// instruction — decomposed from the composite description by the store's task descriptions
// (EmbeddedInstructor::PhaseTask) — followed by its caption of that task, or the instruction
// alone where it would abstain; it abstains when the description does not decompose into
// phase_count known tasks.
//
// Ownership and threads: as every InstructionSource (serve/instructor.h); answers are computed
// and delivered on the source's one worker thread. At most 4096 questions wait at once; more are
// answered at once with Unavailable.
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "instruct/instructor.h"
#include "serve/instructor.h"

namespace demian::serve {

// `kind` is "embedded", "fixed" or "random"; `aspect` the ASPECT of fixed:ASPECT ("" otherwise).
// Errors: InvalidArgument for another kind, an ASPECT that is not one of the four, a missing
// options.store_path (or options.rewards_path for embedded); those of loading the reward table
// and building the retrieval index (NotFound, Corrupt, Locked).
Result<std::unique_ptr<InstructionSource>> MakeStoreSource(const std::string& kind, const std::string& aspect,
                                                           const InstructionSourceOptions& options);

// The same over an index already built (tests; callers that share one index between sources);
// `describe` names it in Describe() and the logs. Errors: InvalidArgument for another kind or a
// null instructor (ASPECT is not checked here).
Result<std::unique_ptr<InstructionSource>> MakeStoreSource(
    const std::string& kind, const std::string& aspect, uint64_t seed, std::string describe,
    std::shared_ptr<const instruct::EmbeddedInstructor> instructor);

}  // namespace demian::serve
