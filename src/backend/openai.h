// openai.h — the `openai` backend: OpenAI-compatible chat completions (vLLM, SGLang, TGI,
// llama.cpp server, OpenAI itself) over the project's HTTP client (http_client.h: libcurl's
// multi interface).
//
// Up to `concurrency` HTTP requests are in flight across the configured endpoints. Each
// AnnotationRequest becomes one call answering all of request.aspects (one aspect in per-aspect
// mode, four in joint mode); see openai_request.h for the body layout and reply.h for what is
// accepted back.
//
// Transport (http_client.h, with this struct's values): least-loaded endpoint choice, endpoints
// put aside after `endpoint_failure_limit` consecutive failures for `endpoint_cooldown_s`;
// retries of connection errors, timeouts and HTTP 408/429/5xx with exponential backoff and full
// jitter or the server's Retry-After (capped at retry_after_max_s); at most `max_attempts` HTTP
// requests per body; other 4xx never retried (the job fails with "HTTP 401 from <url>: <body
// excerpt>"); a response body over `max_response_bytes` fails the job (no retry).
//
// Per request, the backend also:
//   * retries (within the same attempt budget) bodies that are not a chat completion and empty
//     content (a thinking model that spent max_tokens);
//   * validates the content; on failure makes one corrective round (previous reply + a user
//     message naming the problem, with a fresh attempt budget); aspects still invalid after it
//     are `failed` with the reason. In joint mode a field that was valid in the first reply is
//     kept. Invalid text is never reported as ok.
//
// The reply records tokens_in/out summed over every HTTP request of the job, tokens_cached
// summed when the server reported it at least once (nullopt otherwise), latency_ms from the
// first send to the final answer (including backoff), attempts = HTTP requests made.
//
// API key: read once at construction from the environment variable named by `api_key_env`
// and sent as "Authorization: Bearer <key>"; no header when the variable is unset or empty
// (local servers). The key never appears in logs, errors or replies; a server body quoted in an
// error has the key redacted.
//
// Threading: Submit may be called from one thread at a time (also from inside `done`). Submit
// returns at once unless `concurrency + max_queued` requests are outstanding (submitted, not yet
// answered): then it blocks until one completes (backpressure); calls made from inside `done`
// never block. `done` runs on the HTTP client's I/O thread; keep it short. Drain() blocks until
// every submitted request has been answered. Destroying the backend answers what is still
// outstanding with failed "cancelled: backend shut down" and joins the I/O thread.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "backend/backend.h"
#include "backend/http_client.h"
#include "common/status.h"

namespace demian::backend {

// Inherited: the transport's settings with the HTTP client's defaults (http_client.h
// HttpTransportOptions: concurrency, timeouts, max_attempts, backoff, the Retry-After cap,
// endpoint put-aside, max_response_bytes). max_attempts counts per body: the corrective round
// gets its own.
struct OpenAiOptions : HttpTransportOptions {
  std::vector<std::string> endpoints;     // base URLs, e.g. "http://127.0.0.1:8000/v1"
  std::string model;                      // sent as "model" and recorded per annotation
  int max_queued = -1;                    // outstanding beyond concurrency before Submit blocks; -1 = concurrency
  std::string api_key_env = "OPENAI_API_KEY";
  bool no_thinking = false;               // chat_template_kwargs.enable_thinking = false
  int max_tokens = 256;
  double temperature = 0.2;
};

// Counters for tests, benchmarks and the run summary. A snapshot; safe to call any time. The
// transport's (http_client.h: endpoints with their chat/completions URLs, requests, retries not
// counting corrective rounds, max_in_flight), plus the corrective rounds.
struct OpenAiStats : HttpStats {
  int64_t corrections = 0;  // corrective rounds
};

class OpenAiBackend : public Backend {
 public:
  ~OpenAiBackend() override;
  std::string name() const override { return "openai"; }
  std::string model() const override;
  bool needs_frames() const override { return true; }
  void Submit(AnnotationRequest request, std::function<void(AnnotationReply)> done) override;
  void Drain() override;
  OpenAiStats Stats() const;

  struct Impl;

 private:
  friend Result<std::unique_ptr<Backend>> MakeOpenAiBackend(const OpenAiOptions& options);
  explicit OpenAiBackend(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Validates the options and starts the HTTP client. kInvalidArgument: no endpoint, an endpoint
// that is not an http(s) URL, no model, concurrency < 1, max_attempts < 1, max_tokens < 1.
// kNotFound: libcurl cannot be loaded; kInternal: it could not be initialised. The returned
// object is an OpenAiBackend.
Result<std::unique_ptr<Backend>> MakeOpenAiBackend(const OpenAiOptions& options);

}  // namespace demian::backend
