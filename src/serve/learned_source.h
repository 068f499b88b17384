// learned_source.h — the `learned` instruction source: a learned-instructor checkpoint (`demian
// train-instructor`) served by a child `demian-learn instructor-server` on a free 127.0.0.1 port
// and asked through the `openai` source (openai_source.h), exactly as a vLLM-served fine-tuned
// VLM would be. The demian binary itself never loads LibTorch.
//
// The child is started when the source is made (it prints a JSON line with its port when it
// listens; MakeLearnedSource waits up to options.learned_startup for it) and is sent SIGTERM and
// reaped when the source is destroyed. Its stderr is the caller's.
//
// Ownership and threads: as every InstructionSource (serve/instructor.h).
#pragma once

#include <memory>

#include "common/status.h"
#include "serve/instructor.h"

namespace demian::serve {

// Errors: InvalidArgument without options.checkpoint; Unavailable when demian-learn cannot be
// started or exits (or says nothing) before listening, with what it printed; MakeOpenAiSource's.
Result<std::unique_ptr<InstructionSource>> MakeLearnedSource(const InstructionSourceOptions& options);

}  // namespace demian::serve
