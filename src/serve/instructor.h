// instructor.h — where the proxy's annotations come from: an asynchronous InstructionSource.
//
// The instructor maps the task description plus up to three RGB frames of an observation to
// one short annotation (at most two sentences) or to nothing (abstain). The proxy asks once per
// episode (or per composite phase) and keeps relaying requests while the answer is pending, so
// every source is asynchronous: Ask() returns at once and calls `done` later, on a thread of the
// source's choosing. Callers must not assume which thread; the proxy posts the answer back onto
// the connection's strand.
//
// This header is the interface only; each source lives in its own file and the factory that
// builds one from its spec (`--instructor SPEC`) in instructor_factory.h, which lists them:
// text:TEXT (text_source.h), openai (openai_source.h), embedded, fixed:ASPECT, random
// (store_source.h), learned (learned_source.h). Dependencies run one way: factory -> sources ->
// this interface.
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

// The options of the built-in sources (instructor_factory.h); each reads the fields marked for it.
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

}  // namespace demian::serve
