// http_client.h — the project's one HTTP client: JSON bodies POSTed to a pool of endpoints over
// libcurl's multi interface (curl_loader.h loads libcurl on first use). Both of DeMiAn's HTTP
// callers use it and so follow the same transport rules: the `openai` annotation backend
// (openai.h) and the `openai` instruction source of `demian serve` / `demian instruct`
// (serve/openai_source.h). What a body means, and what a reply must say, is theirs.
//
// One I/O thread owns the multi handle and keeps up to `concurrency` requests in flight across
// the endpoints. Per request (one Post), the client:
//   * sends to the least-loaded endpoint that is not put aside; an endpoint with
//     `endpoint_failure_limit` consecutive connection errors/timeouts/5xx is put aside for
//     `endpoint_cooldown_s`, then tried again (one more failure puts it aside again). When
//     every endpoint is put aside, the one that comes back soonest is used anyway: retries are
//     already spaced by backoff, and stalling would only hide the outage;
//   * bounds the connection set-up by `connect_timeout_s` and each attempt by `timeout_s`;
//   * retries connection errors, timeouts, HTTP 408/429/5xx and 2xx bodies that the caller's
//     `check` refuses, with exponential backoff and full jitter (delay uniform in
//     [0, min(backoff_max_s, backoff_base_s*2^k)]), or exactly the server's Retry-After
//     (delta-seconds or HTTP date, capped at retry_after_max_s) when it sends one; at most
//     `max_attempts` HTTP requests per Post;
//   * never retries other statuses: the request fails with "HTTP 401 from <url>: <excerpt>";
//   * bounds a response body to `max_response_bytes`: a larger one fails the request (no retry).
//
// API key: `api_key` is sent as "Authorization: Bearer <key>" (no header when empty). Callers
// read it from the environment (a variable the user names; never a flag value or a file), and
// it never appears in logs, errors or results: every message the client makes has it replaced by
// "[redacted]", server bodies quoted in errors included, and Redact() does the same for the
// caller's own messages.
//
// Errors in HttpResult::status:
//   Unavailable      "gave up after N attempts: <last reason>" once max_attempts is spent on
//                    retryable failures (the code of a reason the check gave is kept); "response
//                    from <url> larger than N bytes"; "cancelled: client shut down" (cancelled).
//   InvalidArgument  "HTTP <status> from <url>: <body excerpt>" for a status that is not retried.
//   Internal         libcurl could not create a handle or refused a transfer.
// Make's errors: InvalidArgument (no endpoint, one that is not an http(s) URL, concurrency or
// max_attempts < 1, a timeout <= 0); NotFound (libcurl cannot be loaded); Internal (libcurl
// could not be initialised).
//
// Threading: Post and Stats may be called from any thread, also from inside `check` and `done`;
// Post never blocks (callers that want backpressure count their own outstanding requests).
// `check` and `done` run on the I/O thread; keep them short. `done` is called exactly once per
// Post, except for a Post made while the client is being destroyed, which is dropped (its
// callbacks are destroyed uncalled). Destroying the client answers every request not yet
// answered with a cancelled result, on the I/O thread, and joins it.
// Ownership: the client owns its requests (bodies, callbacks) until `done` has been called.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::backend {

// The transport's rules above, as numbers. The callers' own option structs derive from it
// (openai.h OpenAiOptions), so each rule has one name and one default.
struct HttpTransportOptions {
  int concurrency = 8;  // requests in flight, all endpoints together
  double connect_timeout_s = 10;
  double timeout_s = 120;  // whole request, per attempt
  int max_attempts = 5;    // HTTP requests per Post
  double backoff_base_s = 0.5;
  double backoff_max_s = 30;
  double retry_after_max_s = 120;
  int endpoint_failure_limit = 3;  // consecutive failures before an endpoint is put aside
  double endpoint_cooldown_s = 30;
  size_t max_response_bytes = 4 << 20;
};

struct HttpClientOptions : HttpTransportOptions {
  std::string name = "http";      // log prefix, e.g. "openai"
  std::vector<std::string> urls;  // the full URL of each endpoint (POST target)
  std::string api_key;            // bearer key; "" = no Authorization header
};

// Counters for tests, benchmarks and run summaries. A snapshot.
struct HttpStats {
  struct Endpoint {
    std::string url;
    int64_t requests = 0;   // HTTP requests sent
    int64_t failures = 0;   // connection errors, timeouts, 5xx
    int64_t put_aside = 0;  // times it was put aside
  };
  std::vector<Endpoint> endpoints;
  int64_t requests = 0;   // HTTP requests sent, all endpoints
  int64_t retries = 0;    // requests sent again after a retryable failure
  int max_in_flight = 0;  // most requests in flight at once
};

struct HttpResult {
  Status status;  // Ok: `body` is a 2xx body that `check` accepted
  std::string body;
  std::string url;   // the endpoint of the last attempt ("" when none was made)
  int attempts = 0;  // HTTP requests made for this Post
  std::optional<std::chrono::steady_clock::time_point> first_send;  // when the first one went out
  bool cancelled = false;                                           // the client was destroyed first
};

// What the caller says of a 2xx body (`url`: the endpoint that sent it): Ok accepts it, an error
// retries the request like a transport failure, its message the reason. A null check accepts
// every 2xx body.
using HttpCheck = std::function<Status(const std::string& body, const std::string& url)>;
using HttpDone = std::function<void(HttpResult)>;

class HttpClient {
 public:
  // Validates the options, loads and initialises libcurl, and starts the I/O thread.
  static Result<std::unique_ptr<HttpClient>> Make(const HttpClientOptions& options);
  ~HttpClient();
  HttpClient(const HttpClient&) = delete;
  HttpClient& operator=(const HttpClient&) = delete;

  // Queues one JSON POST of `body`; `done` gets the outcome.
  void Post(std::string body, HttpCheck check, HttpDone done);

  // `text` with the API key replaced by "[redacted]".
  std::string Redact(std::string text) const;
  // True on the I/O thread (inside `check` or `done`).
  bool OnIoThread() const;
  HttpStats Stats() const;
  const HttpClientOptions& options() const;

  struct Impl;

 private:
  explicit HttpClient(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::backend
