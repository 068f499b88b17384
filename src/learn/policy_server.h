// policy_server.h — `demian policy`: a trained Policy behind the openpi websocket protocol, so
// `demian eval`, `demian serve` and openpi's own clients reach it like any openpi server.
//
// The protocol as openpi's WebsocketPolicyServer speaks it (SPEC.md section 7, codec in
// serve/openpi_codec.h): `GET /healthz` answers 200 without upgrading (other plain HTTP
// requests get 426); after the handshake the server sends the metadata frame — a msgpack map
// {"policy": "demian-vla", "step", "action_horizon", "action_dim", "state_dim", "image_size",
// "image_keys": [...], "state_key"} — then answers each binary msgpack observation with a map:
//   "actions"        float32 [horizon, action_dim] (numpy bin-key encoding)
//   "demian/prompt"  str: the prompt the policy acted on (`demian eval` logs it)
//   "policy_timing"  {"infer_ms": float}   "server_timing" {"infer_ms": float}
//   "demian/attention" (only when the request carries "demian/attention": true)
//                    {"tokens": [str], "kinds": [str], "layers": int, "heads": int,
//                     "mean": float32 [tokens], "per_head": float32 [layers, heads, tokens]}
// Observation keys: the checkpoint's image keys (uint8 [H, W, 3] or [3, H, W]; any size),
// its state key (numeric array of state_dim values), "prompt" (str; absent = empty). Keys it does
// not read are ignored. A malformed request — not a msgpack map, a missing or mistyped key, a
// text frame — gets openpi's error form: a text frame with a traceback-style message naming the
// problem, then close code 1011; the server keeps serving other connections.
//
// The websocket side is serve::OpenpiServer. Threading: one accept thread and one thread per
// connection; inference is serialised by the Policy. Ownership: the server borrows the Policy,
// which must outlive it.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "common/status.h"
#include "learn/policy.h"

namespace demian::learn {

struct PolicyServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8000;                 // 0 = a free port
  size_t max_frame_bytes = 64u << 20;
};

class PolicyServer {
 public:
  // Errors: InvalidArgument (host not an IP address), Io (cannot bind).
  static Result<std::unique_ptr<PolicyServer>> Start(Policy& policy, const PolicyServerOptions& options);
  ~PolicyServer();  // Stop()
  uint16_t port() const;
  int64_t requests() const;  // observations answered
  void Stop();

  struct Impl;

 private:
  explicit PolicyServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::learn
