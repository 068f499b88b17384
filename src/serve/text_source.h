// text_source.h — the `text:TEXT` instruction source: answers every question with the constant
// TEXT after `delay` ("text:" abstains). For tests, demos and measuring the proxy with a known
// instructor latency.
//
// Ownership and threads: as every InstructionSource (serve/instructor.h); answers are delivered on
// the source's one worker thread. At most 4096 questions wait at once; more are answered at once
// with Unavailable.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "serve/instructor.h"

namespace demian::serve {

// Never fails; a TEXT that is not a valid annotation (serve/instructor_reply.h) is answered as
// that validation's error (Corrupt) to every question.
std::unique_ptr<InstructionSource> MakeTextSource(std::string text, std::chrono::milliseconds delay);

}  // namespace demian::serve
