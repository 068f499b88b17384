// openpi_server.h — the server side of openpi's websocket policy protocol, for any policy.
//
// As openpi's WebsocketPolicyServer speaks it (SPEC.md section 7): `GET /healthz` answers 200
// without upgrading and any other plain HTTP request 426; after the websocket handshake the
// server sends the metadata frame (msgpack bytes given at Start), then answers each binary
// request frame with the reply frame its session returns. A request the session rejects, or a
// text frame, gets openpi's error form: a text frame with a traceback-style message naming the
// problem, then close code 1011 (internal error); other connections are unaffected.
//
// Users: `demian policy` (learn/policy_server), the reference policies of `demian eval`
// (rollout/reference_policy) and the test fake (tests/testing/fake_policy_server).
//
// Ownership: the server owns one OpenpiSession per connection (made by the factory after the
// handshake, destroyed when the connection ends) and its threads; Stop() or the destructor
// joins them. Threading: one accept thread and one thread per connection; a session is used by
// its connection's thread only; the server's methods are thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "common/status.h"

namespace demian::serve {

class OpenpiSession {
 public:
  virtual ~OpenpiSession() = default;
  // The reply frame (msgpack bytes) for one binary request frame. An error is sent to the client
  // in openpi's form and ends the connection.
  virtual Result<std::string> Answer(std::string_view request) = 0;
};

struct OpenpiServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 0;                     // 0 = a free port
  std::string name = "policy server";    // in error tracebacks and log lines
  std::string metadata;                  // the metadata frame: a msgpack map
  std::chrono::microseconds latency{0};  // added before every reply (a slow policy, for tests)
  size_t max_frame_bytes = 64u << 20;    // larger requests end the connection
};

class OpenpiServer {
 public:
  // `connection` is 1-based, in accept order.
  using SessionFactory = std::function<std::unique_ptr<OpenpiSession>(int64_t connection)>;

  // Errors: InvalidArgument (host not an IP address), Io (cannot listen).
  static Result<std::unique_ptr<OpenpiServer>> Start(const OpenpiServerOptions& options, SessionFactory factory);
  ~OpenpiServer();  // Stop()

  uint16_t port() const;
  std::string url() const;     // ws://127.0.0.1:PORT
  int64_t connections() const; // accepted so far (health checks included)
  int64_t answered() const;    // requests answered with a reply frame

  // Drops every open connection abruptly (TCP shutdown, no close frame): a crashed server.
  void DropConnections();
  // Drops connection `connection`; false when it is not open.
  bool DropConnection(int64_t connection);
  void Stop();

  struct Impl;

 private:
  explicit OpenpiServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::serve
