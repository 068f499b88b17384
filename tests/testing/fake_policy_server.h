// fake_policy_server.h — a stand-in openpi policy server speaking the real protocol, for tests,
// the benchmark and trying `demian serve` without a GPU.
//
// Like openpi's WebsocketPolicyServer: `GET /healthz` -> 200; after the websocket handshake it
// sends the metadata frame, then answers each msgpack observation with a reply map holding
// "actions" (float32 [horizon, dim], numpy bin-key encoding), "server_timing" {"infer_ms"}, and,
// for tests, "demian_fake/prompt" (the prompt it received) and an optional done-flag that rises
// to 1.0 on every `done_every`-th request of a connection. A request that is not a msgpack map,
// or whose "prompt" is not a str, gets openpi's error form (text frame, close 1011).
// Every received request is recorded (prompt, time, connection) and optionally appended to a
// JSONL file.
//
// Threading: one accept thread and one thread per connection; public methods are thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::serve {

struct FakePolicyOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 0;                       // 0 = a free port
  std::chrono::microseconds latency{0};    // simulated inference time per request
  int horizon = 10;
  int action_dim = 8;
  std::string metadata_json = "{}";        // a JSON object, sent as the msgpack metadata map
  std::string done_key;                    // "" = no done-flag in replies
  int done_every = 0;                      // 1.0 on requests done_every, 2*done_every, ... (1-based)
  bool echo_prompt = true;                 // add "demian_fake/prompt" to replies
  std::string prompts_log;                 // JSONL of received requests; "" = none
  size_t max_frame_bytes = 64u << 20;
};

struct ReceivedRequest {
  int64_t connection = 0;
  int64_t index = 0;            // per connection, 0-based
  bool has_prompt = false;
  std::string prompt;
  std::vector<std::string> keys;
  size_t bytes = 0;
  std::chrono::steady_clock::time_point received;
};

class FakePolicyServer {
 public:
  // Errors: InvalidArgument (bad metadata JSON), Io (cannot bind).
  static Result<std::unique_ptr<FakePolicyServer>> Start(const FakePolicyOptions& options);
  ~FakePolicyServer();  // Stop()

  uint16_t port() const;
  std::string url() const;  // ws://127.0.0.1:PORT

  std::vector<ReceivedRequest> Requests() const;
  std::string LastRawRequest() const;  // the bytes of the most recent request
  std::string LastRawReply() const;    // the bytes of the most recent reply
  int64_t connections() const;

  // Drops every open connection abruptly (TCP shutdown, no close frame): an upstream crash.
  void DropConnections();
  // Drops connection `connection` (1-based, in accept order). Returns false if it is not open.
  bool DropConnection(int64_t connection);
  void Stop();

  struct Impl;

 private:
  explicit FakePolicyServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::serve
