// proxy.h — `demian serve`: a websocket proxy that sits where a robot client expects its openpi
// policy server and splices instructor annotations into the prompt.
//
// For each client connection the proxy connects upstream, reads the server's metadata frame and
// sends it to the client first, then relays every request upstream and every reply back. Replies
// pass unchanged; requests pass unchanged except for their "prompt" value (and the `demian/reset`
// key, which is removed). Episode logic (when to ask, which prompt, composite phases, metrics)
// lives in episode.h; the codec in openpi_codec.h; the counters, the metrics file and the
// summary in proxy_stats.h; which observation arrays the instructor sees in
// observation_images.h.
//
// Errors towards the client take openpi's form: a text frame with the message, then close 1011.
// That happens for malformed msgpack, wrong types, frames over the size limit, and an upstream
// that is down or drops; other clients are unaffected and a new client connects upstream anew.
// `GET /healthz` answers 200 without upgrading. With an API key configured, the upgrade request
// must carry `Authorization: Api-Key KEY` (what openpi's client sends) or `Api-Key: KEY`.
//
// Threading: an Asio io_context run by `threads` threads; each connection's handlers run on its
// own strand, instructor answers are posted back onto it. Proxy's public methods are thread-safe.
// Ownership: the proxy owns the instruction source and destroys it on Stop().
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "serve/episode.h"
#include "serve/instructor.h"

namespace demian::serve {

struct WsUrl {
  std::string host;
  std::string port;
  std::string path = "/";
  std::string ToString() const { return "ws://" + host + ":" + port + path; }
};
// Parses ws://HOST[:PORT][/PATH] (also HOST:PORT alone). Errors: InvalidArgument (wss:// is not
// supported: put a TLS terminator in front).
Result<WsUrl> ParseWsUrl(const std::string& url);

struct ProxyOptions {
  std::string upstream;                 // ws://HOST:PORT of the openpi policy server
  std::string listen_host = "127.0.0.1";
  uint16_t listen_port = 8001;          // 0 picks a free port (see Proxy::port())
  int threads = 2;
  size_t max_frame_bytes = 64u << 20;   // per websocket message, both directions
  std::string reset_key = "demian/reset";
  std::vector<std::string> image_keys;  // observation keys of the instructor's frames; empty = auto
  EpisodeConfig episode;                // its `phases` pointer is set by the proxy to `phases`
  PhaseTable phases;
  std::chrono::milliseconds instructor_timeout{10000};
  std::chrono::milliseconds connect_timeout{10000};
  std::string api_key;                  // required from clients when non-empty (never logged)
  std::string upstream_api_key;         // sent upstream as `Authorization: Api-Key KEY`
  std::string metrics_path;             // JSONL, one line per episode; "" = none
};

class Proxy {
 public:
  // Binds, starts the threads and returns a running proxy. `source` may be null when the mode is
  // off. Errors: InvalidArgument for bad options, Io when the address cannot be bound or the
  // metrics file cannot be opened.
  static Result<std::unique_ptr<Proxy>> Start(ProxyOptions options, std::unique_ptr<InstructionSource> source);
  ~Proxy();  // Stop()

  uint16_t port() const;

  // Ends every connection (their episodes are written to the metrics file with end "shutdown"),
  // joins the threads and destroys the instruction source. Idempotent.
  void Stop();

  // Totals so far: episodes, requests, instructor outcomes, mean/median injected step and time,
  // proxy overhead p50/p99. The same object the CLI prints on shutdown.
  nlohmann::json Summary() const;

  struct Impl;

 private:
  explicit Proxy(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::serve
