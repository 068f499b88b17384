// proxy_stats.h — what `demian serve` counts and writes: connections, episodes, requests,
// instructor outcomes (asked, ok, abstained, failed, timeout, late), upstream failures and bad
// requests; per episode the injected step and time and the instructor's first latency; per
// request the proxy's own overhead (a bounded sample of 2^20). Ended episodes go to the metrics
// file (JSONL, one Episode::Metrics line each, flushed per line) when one is open; Summary() is
// the object the CLI prints on shutdown (Proxy::Summary).
//
// Ownership: the stats own the metrics file (closed by CloseMetrics or the destructor).
// Thread-safety: every method may be called from any thread (the counters and the file have a
// mutex each).
#pragma once

#include <cstdint>
#include <cstdio>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/status.h"
#include "serve/episode.h"

namespace demian::serve {

class ProxyStats {
 public:
  enum class Event {
    kConnection,       // a client connected
    kAsked,            // the instructor was asked
    kAnswered,         // ... and answered with an annotation
    kAbstained,        // ... and abstained
    kFailed,           // ... and failed
    kTimedOut,         // ... and did not answer in time
    kLate,             // an answer came for an episode or question that had moved on
    kUpstreamFailure,  // the policy server was unreachable, refused or sent an error frame
    kBadRequest,       // a client frame the proxy could not relay
  };

  ProxyStats() = default;
  ~ProxyStats();
  ProxyStats(const ProxyStats&) = delete;
  ProxyStats& operator=(const ProxyStats&) = delete;

  // Appends ended episodes to `path` from now on. Errors: Io when it cannot be opened.
  Status OpenMetrics(const std::string& path);
  void CloseMetrics();

  void Count(Event event);
  // One relayed request, the proxy's own time on it in microseconds.
  void RecordOverhead(double us);
  // An ended episode (`reason`: Episode::Metrics' "end"): counted, and written to the metrics file.
  void WriteEpisode(const Episode& episode, const std::string& reason);

  // {"event": "summary", "mode", "connections", "episodes", "requests", "instructor": {...},
  //  "injected_step", "injected_wall_s", "instructor_latency_s" ({n, mean, median} each),
  //  "upstream_failures", "bad_requests", "overhead_ms": {n, p50, p99}}.
  nlohmann::json Summary(InjectionMode mode) const;

 private:
  mutable std::mutex mu_;
  int64_t connections_ = 0, episodes_ = 0, requests_ = 0;
  int64_t asked_ = 0, answered_ = 0, abstained_ = 0, failed_ = 0, timed_out_ = 0, late_ = 0;
  int64_t upstream_failures_ = 0, bad_requests_ = 0;
  std::vector<double> injected_steps_, injected_walls_, latencies_;
  std::vector<float> overhead_us_;  // bounded sample of all requests

  std::mutex metrics_mu_;
  std::FILE* metrics_ = nullptr;
};

}  // namespace demian::serve
