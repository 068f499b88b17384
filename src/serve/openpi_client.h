// openpi_client.h — a blocking openpi websocket client and a robot-loop driver built on it.
//
// OpenpiClient speaks the protocol of openpi's WebsocketClientPolicy: connect (optionally with
// `Authorization: Api-Key KEY`), read the metadata frame, then one binary request frame and one
// binary reply frame at a time. A text frame from the server is openpi's error form; Infer then
// returns Unavailable carrying the text, and close_code() reports the close code that followed
// (1011). Used by tools/robot_client, the tests and the benchmark.
//
// RunRobotLoop drives a simulated robot: at a fixed control rate it executes one action per step
// and requests a new chunk every `replan_steps` steps (blocking, as openpi's examples do), sending
// `cameras` HxWx3 uint8 images, a float32 state and the prompt. It reports the step timing, so a
// caller can see whether anything delayed a control step, and the prompt each request reached the
// policy with when the server echoes it (the fake policy server's "demian_fake/prompt" reply key).
//
// Ownership: an OpenpiClient owns its socket and websocket stream (closed on destruction);
// RunRobotLoop owns the client it connects. Replies are returned as owned values.
// Thread-safety: an OpenpiClient is used by one thread at a time.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::serve {

class OpenpiClient {
 public:
  struct Options {
    std::string api_key;                 // sent as `Authorization: Api-Key KEY` when non-empty
    size_t max_frame_bytes = 64u << 20;
  };
  // Connects to ws://HOST:PORT[/PATH] and reads the metadata frame. Errors: Unavailable (refused,
  // handshake failed, no metadata), InvalidArgument (bad URL).
  static Result<std::unique_ptr<OpenpiClient>> Connect(const std::string& url, const Options& options);
  static Result<std::unique_ptr<OpenpiClient>> Connect(const std::string& url) { return Connect(url, Options{}); }
  ~OpenpiClient();

  const std::string& metadata() const { return metadata_; }  // raw msgpack bytes

  // Sends one observation and waits for the reply frame's bytes. Errors: Unavailable when the
  // server answered with a text frame (message = its text) or the connection dropped.
  Result<std::string> Infer(std::string_view request);

  int close_code() const { return close_code_; }  // 0 until the server closed
  void Close();
  // Shuts the socket down so a blocked Infer returns Unavailable at once (a watchdog's way to
  // give up on a slow server). The one method that may be called from another thread.
  void Abort();

  struct Impl;

 private:
  explicit OpenpiClient(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  std::string metadata_;
  int close_code_ = 0;
  std::atomic<int> fd_{-1};
};

// An observation like LIBERO's/RoboCasa's: `cameras` images (keys in image_keys order) of
// size x size x 3 uint8, "observation/state" float32[state_dim], and "prompt". `seed` varies the
// pixels. Extra boolean keys are added as given.
std::string MakeObservation(const std::string& prompt, int cameras, int size, int state_dim, uint32_t seed,
                            const std::vector<std::pair<std::string, bool>>& extra_bools = {});

struct RobotLoopOptions {
  std::string url;
  std::string api_key;
  double rate_hz = 10;
  int replan_steps = 5;   // actions executed per chunk
  int steps = 50;         // control steps to run
  std::string prompt = "pick up the red cube";
  int cameras = 3;
  int image_size = 224;
  int state_dim = 8;
  std::string trigger_key;           // observation key set true on `trigger_requests`
  std::set<int> trigger_requests;    // 0-based request indices
  std::set<int> reset_requests;      // requests that carry `demian/reset: true`
};

struct RobotLoopReport {
  double period_s = 0;
  double first_step_delay_s = 0;       // from the first request to the first executed action
  std::vector<double> step_times_s;    // execution time of each step, from the first request
  std::vector<double> gaps_s;          // between consecutive steps
  std::vector<double> infer_s;         // request round trips
  std::vector<double> request_times_s; // when each request was sent, from the first request
  std::vector<std::string> prompts;    // per request: the prompt the server echoed ("" if none)
  double max_gap_s() const;
  nlohmann::json ToJson() const;
};

// Errors: whatever Connect or Infer return (with the request index in the message).
Result<RobotLoopReport> RunRobotLoop(const RobotLoopOptions& options);

}  // namespace demian::serve
