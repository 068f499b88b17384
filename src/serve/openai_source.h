// openai_source.h — the `openai` instruction source: a served, fine-tuned instructor behind an
// OpenAI-compatible chat-completions endpoint (vLLM, SGLang, llama.cpp server, a hosted API, or
// `demian-learn instructor-server`, which the `learned` source starts: learned_source.h).
//
// One question is one POST of {"model", "messages": [optional system message, user message of up
// to three JPEG data: URL image_url parts then the task text (plus "(phase k of n)" for a
// composite phase)], "max_tokens", "temperature": 0} to <endpoint>/chat/completions; the answer
// is the reply's content as serve/instructor_reply.h ParseInstructorReply reads it ("" = abstain).
//
// Transport: the project's HTTP client (backend/http_client.h) with options.timeout per attempt,
// options.connect_timeout, options.max_attempts HTTP requests per question (retries with backoff
// and Retry-After), two requests in flight, replies bounded to 4 MiB. options.api_key (read from
// the environment by the caller) is sent as a bearer key and never logged; server bodies quoted
// in errors have it redacted.
//
// Errors passed to `done`, each prefixed "openai instructor at <url>: ": Unavailable (endpoint
// down, timeout, HTTP 408/429/5xx after the last attempt, too many pending questions),
// InvalidArgument (another HTTP status, a frame that cannot be encoded), Corrupt (a reply that is
// not a valid annotation: instructor_reply.h).
//
// Ownership and threads: as every InstructionSource (serve/instructor.h). Frames are encoded on
// the source's worker thread, requests run on the HTTP client's I/O thread, which delivers the
// answers. At most 256 questions are outstanding at once; more are answered at once with
// Unavailable.
#pragma once

#include <memory>

#include "common/status.h"
#include "serve/instructor.h"

namespace demian::serve {

// Errors: InvalidArgument without options.endpoint, for one that is not an http(s) URL, or for
// max_attempts < 1 or a timeout <= 0; NotFound when libcurl cannot be loaded.
Result<std::unique_ptr<InstructionSource>> MakeOpenAiSource(const InstructionSourceOptions& options);

}  // namespace demian::serve
