// instructor.h — where the proxy's annotations come from: an asynchronous InstructionSource.
//
// The instructor maps the task description plus up to three RGB frames of an observation to
// one short annotation (at most two sentences) or to nothing (abstain). The proxy asks once per
// episode (or per composite phase) and keeps relaying requests while the answer is pending, so
// every source is asynchronous: Ask() returns at once and calls `done` later, on a thread of the
// source's choosing. Callers must not assume which thread; the proxy posts the answer back onto
// the connection's strand.
//
// Sources built here:
//   text:TEXT    constant TEXT after `delay` (tests and demos; "text:" abstains)
//   openai       a served, fine-tuned instructor behind an OpenAI-compatible chat-completions
//                endpoint (vLLM, SGLang, llama.cpp server, a hosted API), asked through the
//                project's HTTP client (backend/http_client.h)
// Store-backed sources (instruct/instructor.h; the index is built when the source is made):
//   embedded     the retrieval instructor over an annotation store (options.store_path) and reward
//                table (options.rewards_path): reward-weighted aspect, nearest segment's caption
//   fixed:ASPECT the store's caption of ASPECT for the task ("fixed-aspect GT injection")
//   random       a uniformly random aspect per question (per episode), from options.seed, logged
// A LibTorch-trained one (serve/learned_source.h):
//   learned      a `demian train-instructor` checkpoint (options.checkpoint) served by a child
//                `demian-learn instructor-server` and asked through the openai source
//
// Ownership: the caller owns the source and must keep it alive until every Ask has called back or
// the source is destroyed; destroying a source drops answers not yet delivered (their `done` is
// destroyed without being called) and joins its threads.
// Thread-safety: Ask may be called from any thread concurrently.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "serve/instructor_reply.h"  // ValidateAnnotation: what a source may answer

namespace demian::serve {

struct InstructorInput {
  std::string task;            // the task description the robot client sent
  std::vector<Image> images;   // up to three RGB frames of the observation (may be empty)
  // For composite tasks asked per phase (dynamic-instructor): the phase index (0-based) and
  // count; -1/0 for an atomic task.
  int phase = -1;
  int phase_count = 0;
};

// nullopt = the instructor abstains (the task prompt stays as it is).
using InstructorAnswer = Result<std::optional<std::string>>;
using InstructorCallback = std::function<void(InstructorAnswer)>;

class InstructionSource {
 public:
  virtual ~InstructionSource() = default;
  // Starts one question; `done` is called exactly once unless the source is destroyed first.
  // Errors passed to `done`: Unavailable (endpoint down, timeout), Corrupt (a reply that is not a
  // valid annotation), InvalidArgument (input the source cannot use).
  virtual void Ask(InstructorInput input, InstructorCallback done) = 0;
  // Short description for logs and metrics, e.g. "openai(http://127.0.0.1:8002/v1, my-model)".
  virtual std::string Describe() const = 0;
};

struct InstructionSourceOptions {
  std::chrono::milliseconds delay{0};     // text: answer latency
  std::string endpoint;                   // openai: base URL, e.g. http://127.0.0.1:8002/v1
  std::string model;                      // openai: model name sent in the request
  std::string api_key;                    // openai: bearer key (from the environment; never logged)
  std::chrono::milliseconds timeout{10000};  // openai: HTTP timeout per attempt
  std::chrono::milliseconds connect_timeout{10000};  // openai: connection set-up
  int max_attempts = 1;                   // openai: HTTP requests per question (retries: backoff, Retry-After)
  int max_tokens = 160;                   // openai: completion budget
  int jpeg_quality = 90;                  // openai: quality of the data: URL JPEGs
  std::string system_prompt;              // openai: optional system message
  // For the store-backed sources (embedded, fixed:ASPECT, random), filled by the CLI.
  std::string store_path;
  std::string rewards_path;
  uint64_t seed = 0;
  // For the learned source.
  std::string checkpoint;                              // demian train-instructor --out
  int learned_threads = 1;                             // LibTorch threads of the child server
  std::chrono::milliseconds learned_startup{120000};   // wait this long for it to listen
};

// Builds a source from its spec ("text:...", "openai", "embedded", "fixed:ASPECT", "random",
// "learned").
// Errors: InvalidArgument for an unknown spec or missing options (e.g. openai without an
// endpoint); Unavailable for a spec that names a source not available in this build.
Result<std::unique_ptr<InstructionSource>> MakeInstructionSource(const std::string& spec,
                                                                 const InstructionSourceOptions& options);

// EXTENSION POINT: a factory for spec prefix `name` ("embedded", "fixed", "random"); the spec's
// text after "name:" (or "") is passed as `arg`. A registered factory takes precedence over the
// built-in ones. Call it explicitly (e.g. from src/cli/serve.cc) rather than from a static
// initializer, which a static library may drop. A null factory unregisters. Thread-safe.
using InstructionSourceFactory = std::function<Result<std::unique_ptr<InstructionSource>>(
    const std::string& arg, const InstructionSourceOptions& options)>;
void RegisterInstructionSourceFactory(const std::string& name, InstructionSourceFactory factory);

}  // namespace demian::serve
