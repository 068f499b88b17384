// reference_policy.h — the two reference policies of `demian eval` and the websocket server that
// serves any per-connection policy over openpi's protocol (rollout/protocol.h).
//
// Scripted expert: reads "observation/privileged" (object positions; the harness sends it only
// with --privileged) and the prompt. It follows the atomic task whose text occurs earliest in
// the prompt (so "task + annotation" prompts work, and a composite description makes it do only
// the first subgoal: the expert follows the current prompt, it does not plan composites). When
// that task changes it plans anew from the measured end-effector with the sample generator's
// controller (sample::MakePlan), so its actions are those of the demonstrations. It returns
// `horizon` rows per request, assumes `replan_steps` of them were executed, and sets "done" once
// its plan has run out. A prompt naming no task holds the gripper where it is.
//
// Random policy: per request one target drawn uniformly above the table (x 0.2..0.7, y -0.4..0.4,
// z 0.05..0.30 m) and a random gripper command, repeated over the chunk. It never descends to
// the button, so it stays near 0% on every task.
//
// PolicyServer: like openpi's WebsocketPolicyServer — `GET /healthz` 200, metadata frame first,
// one reply per request, errors in openpi's form (text frame, close 1011). One thread per
// connection, each with its own PolicySession from the factory. `latency` delays every reply
// (a slow policy, for tests).
//
// Ownership: the server owns its sessions and threads; Stop() (or the destructor) joins them.
// Thread-safety: PolicyServer's methods are thread-safe; a PolicySession is used by one thread.
// Errors: Start: InvalidArgument (bad host), Io (cannot listen). Sessions: InvalidArgument for an
// observation they cannot act on (the expert without the privileged key), sent as openpi errors.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "common/status.h"
#include "sample/tasks.h"

namespace demian::rollout {

class PolicySession {
 public:
  virtual ~PolicySession() = default;
  // One reply frame for one request frame.
  virtual Result<std::string> Answer(std::string_view request) = 0;
};

struct ExpertOptions {
  int horizon = 10;
  int replan_steps = 8;  // rows the client executes per request (demian eval: 8)
  int fps = 20;          // control rate of the harness
};
std::unique_ptr<PolicySession> MakeExpertSession(const sample::TaskSuite& suite, const ExpertOptions& options);
std::unique_ptr<PolicySession> MakeRandomSession(uint64_t seed, int horizon);

// The atomic task whose text occurs earliest in `prompt` (ties: the longest text), or -1.
int MatchPrompt(const sample::TaskSuite& suite, const std::string& prompt);

struct PolicyServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 0;  // 0 = a free port
  std::string name = "policy";          // metadata {"policy": name}
  std::chrono::milliseconds latency{0}; // added before every reply
  size_t max_frame_bytes = 64u << 20;
};

class PolicyServer {
 public:
  using SessionFactory = std::function<std::unique_ptr<PolicySession>()>;
  static Result<std::unique_ptr<PolicyServer>> Start(const PolicyServerOptions& options, SessionFactory factory);
  ~PolicyServer();  // Stop()

  uint16_t port() const;
  std::string url() const;  // ws://127.0.0.1:PORT
  int64_t connections() const;
  // Drops every open connection (TCP shutdown, no close frame): a crashed policy server.
  void DropConnections();
  void Stop();

  struct Impl;

 private:
  explicit PolicyServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::rollout
