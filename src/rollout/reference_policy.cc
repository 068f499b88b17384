#include "rollout/reference_policy.h"

#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <iterator>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "rollout/protocol.h"
#include "sample/scene.h"
#include "serve/openpi_codec.h"

namespace demian::rollout {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

int MatchPrompt(const sample::TaskSuite& suite, const std::string& prompt) {
  int best = -1;
  size_t best_at = std::string::npos;
  for (size_t k = 0; k < suite.atomic.size(); ++k) {
    size_t at = prompt.find(suite.atomic[k].text);
    if (at == std::string::npos) continue;
    if (best < 0 || at < best_at || (at == best_at && suite.atomic[k].text.size() > suite.atomic[best].text.size())) {
      best = static_cast<int>(k);
      best_at = at;
    }
  }
  return best;
}

namespace {

sample::Vec3 Vec(const std::vector<float>& p, int at) { return {p[at], p[at + 1], p[at + 2]}; }

// The object positions the expert plans with, from the privileged vector.
sample::Layout LayoutFromPrivileged(const std::vector<float>& p) {
  sample::Layout l;
  const int cubes[2] = {kPrivRedCube, kPrivBlueCube};
  const int pads[2] = {kPrivGreenPad, kPrivYellowPad};
  for (int k = 0; k < 2; ++k) {
    l.cube[k] = Vec(p, cubes[k]);
    l.cube_present[k] = std::isfinite(p[cubes[k]]);
    l.pad[k] = Vec(p, pads[k]);
    l.pad_present[k] = std::isfinite(p[pads[k]]);
  }
  l.drawer_open = p[kPrivDrawerOpen];
  const sample::Vec3 handle = Vec(p, kPrivHandle);
  // Inverse of Layout::HandleCentre.
  l.cabinet = {handle[0] + 0.145 + l.drawer_open, handle[1], 0.0};
  l.button = Vec(p, kPrivButton);
  return l;
}

class ExpertSession : public PolicySession {
 public:
  ExpertSession(const sample::TaskSuite& suite, const ExpertOptions& o) : suite_(suite), options_(o) {}

  Result<std::string> Answer(std::string_view request) override {
    DEMIAN_ASSIGN_OR_RETURN(ObservationView obs, ParseObservation(request));
    if (obs.privileged.size() < static_cast<size_t>(kPrivilegedDim))
      return Status::InvalidArgument("the scripted expert needs \"observation/privileged\" (run demian eval --privileged)");
    if (obs.state.size() < static_cast<size_t>(kStateDim))
      return Status::InvalidArgument("the scripted expert needs \"observation/state\" float32[4]");
    const sample::Vec3 eef = {obs.state[0], obs.state[1], obs.state[2]};
    const int task = MatchPrompt(suite_, obs.prompt);
    if (task != task_ || !plan_) {
      task_ = task;
      plan_.reset();
      t_ = 0;
      if (task >= 0) {
        const double gripper = obs.state[3] > 0.5 ? 1.0 : 0.0;
        plan_ = sample::MakePlan(suite_.atomic[task].goal, LayoutFromPrivileged(obs.privileged), eef, gripper,
                                 options_.fps);
      } else {
        hold_ = eef;
        hold_gripper_ = obs.state[3] > 0.5 ? 1.0 : 0.0;
      }
    }
    std::vector<Action> actions(static_cast<size_t>(options_.horizon));
    for (int i = 0; i < options_.horizon; ++i) {
      if (plan_) {
        plan_->CommandAt(static_cast<double>(t_ + i + 1), &actions[i].target, &actions[i].gripper);
      } else {
        actions[i].target = hold_;
        actions[i].gripper = hold_gripper_;
      }
    }
    t_ += options_.replan_steps;
    const bool done = plan_ && t_ >= plan_->frames();
    return EncodeActions(actions, done, obs.prompt);
  }

 private:
  const sample::TaskSuite& suite_;
  ExpertOptions options_;
  int task_ = -2;
  std::optional<sample::Plan> plan_;
  int t_ = 0;
  sample::Vec3 hold_{};
  double hold_gripper_ = 1.0;
};

class RandomSession : public PolicySession {
 public:
  RandomSession(uint64_t seed, int horizon) : rng_(seed), horizon_(horizon) {}
  Result<std::string> Answer(std::string_view request) override {
    DEMIAN_ASSIGN_OR_RETURN(ObservationView obs, ParseObservation(request));
    Action a;
    a.target = {rng_.Uniform(0.2, 0.7), rng_.Uniform(-0.4, 0.4), rng_.Uniform(0.05, 0.30)};
    a.gripper = rng_.Uniform(0, 1) < 0.5 ? 0.0 : 1.0;
    return EncodeActions(std::vector<Action>(static_cast<size_t>(horizon_), a), std::nullopt, obs.prompt);
  }

 private:
  sample::Rng rng_;
  int horizon_;
};

}  // namespace

std::unique_ptr<PolicySession> MakeExpertSession(const sample::TaskSuite& suite, const ExpertOptions& options) {
  return std::make_unique<ExpertSession>(suite, options);
}

std::unique_ptr<PolicySession> MakeRandomSession(uint64_t seed, int horizon) {
  return std::make_unique<RandomSession>(seed, horizon);
}

// --- the server ---

struct PolicyServer::Impl {
  PolicyServerOptions options;
  SessionFactory factory;
  std::string metadata;
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  uint16_t port = 0;
  std::thread accept_thread;
  std::atomic<bool> stopping{false};
  mutable std::mutex mu;
  // Connection threads; those whose connection ended are joined at the next accept, so a long
  // evaluation (one connection per episode) does not pile up finished threads.
  struct Connection {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::vector<Connection> threads;
  std::map<int64_t, int> open_fds;
  int64_t connections = 0;

  void AcceptLoop() {
    while (!stopping) {
      beast::error_code ec;
      tcp::socket socket(ioc);
      acceptor.accept(socket, ec);
      if (ec || stopping) break;
      std::vector<Connection> finished;
      {
        std::lock_guard lock(mu);
        auto ended = std::stable_partition(threads.begin(), threads.end(), [](const Connection& c) { return !*c.done; });
        std::move(ended, threads.end(), std::back_inserter(finished));
        threads.erase(ended, threads.end());
        int64_t id = ++connections;
        open_fds[id] = socket.native_handle();
        auto done = std::make_shared<std::atomic<bool>>(false);
        threads.push_back({std::thread([this, id, done, s = std::move(socket)]() mutable {
                             Serve(id, std::move(s));
                             *done = true;
                           }),
                           done});
      }
      for (auto& c : finished) c.thread.join();
    }
  }

  void Serve(int64_t id, tcp::socket socket) {
    std::optional<websocket::stream<tcp::socket>> ws;
    // Runs before the socket closes, so DropConnections never shuts down a reused descriptor.
    struct Forget {
      Impl* impl;
      int64_t id;
      ~Forget() {
        std::lock_guard lock(impl->mu);
        impl->open_fds.erase(id);
      }
    } forget{this, id};
    beast::error_code ec;
    socket.set_option(tcp::no_delay(true), ec);
    beast::flat_buffer buf;
    http::request<http::string_body> req;
    http::read(socket, buf, req, ec);
    if (ec) return;
    if (!websocket::is_upgrade(req)) {
      const bool health = req.target() == "/healthz";
      http::response<http::string_body> res(health ? http::status::ok : http::status::upgrade_required, req.version());
      res.body() = health ? "OK\n" : "websocket endpoint\n";
      res.keep_alive(false);
      res.prepare_payload();
      http::write(socket, res, ec);
      return;
    }
    ws.emplace(std::move(socket));
    ws->read_message_max(options.max_frame_bytes);
    ws->auto_fragment(false);
    ws->accept(req, ec);
    if (ec) return;
    std::unique_ptr<PolicySession> session = factory();
    ws->binary(true);
    ws->write(net::buffer(metadata), ec);
    while (!ec && !stopping) {
      beast::flat_buffer in;
      ws->read(in, ec);
      if (ec) return;
      std::string frame = beast::buffers_to_string(in.data());
      Result<std::string> reply = ws->got_binary() ? session->Answer(frame)
                                                   : Result<std::string>(Status::InvalidArgument("text frame"));
      if (options.latency.count() > 0) std::this_thread::sleep_for(options.latency);
      if (!reply.ok()) {
        std::string msg = "Traceback (most recent call last):\n  " + options.name + ": " + reply.status().ToString() + "\n";
        ws->text(true);
        ws->write(net::buffer(msg), ec);
        ws->close(websocket::close_reason(websocket::close_code::internal_error, "Internal server error"), ec);
        return;
      }
      ws->binary(true);
      ws->write(net::buffer(*reply), ec);
    }
  }
};

PolicyServer::PolicyServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PolicyServer::~PolicyServer() { Stop(); }

Result<std::unique_ptr<PolicyServer>> PolicyServer::Start(const PolicyServerOptions& options, SessionFactory factory) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->factory = std::move(factory);
  msgpack::sbuffer mb;
  serve::Packer pk(mb);
  pk.pack_map(1);
  serve::PackStr(pk, "policy");
  serve::PackStr(pk, options.name);
  impl->metadata.assign(mb.data(), mb.size());
  beast::error_code ec;
  auto address = net::ip::make_address(options.host, ec);
  if (ec) return Status::InvalidArgument("host '" + options.host + "' is not an IP address");
  tcp::endpoint ep(address, options.port);
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return Status::Io("policy server cannot listen on " + options.host + ":" + std::to_string(options.port) + ": " +
                            ec.message());
  impl->port = impl->acceptor.local_endpoint().port();
  impl->accept_thread = std::thread([p = impl.get()] { p->AcceptLoop(); });
  return std::unique_ptr<PolicyServer>(new PolicyServer(std::move(impl)));
}

uint16_t PolicyServer::port() const { return impl_->port; }
std::string PolicyServer::url() const { return "ws://127.0.0.1:" + std::to_string(impl_->port); }
int64_t PolicyServer::connections() const {
  std::lock_guard lock(impl_->mu);
  return impl_->connections;
}

void PolicyServer::DropConnections() {
  std::lock_guard lock(impl_->mu);
  for (const auto& [id, fd] : impl_->open_fds) ::shutdown(fd, SHUT_RDWR);
}

void PolicyServer::Stop() {
  if (!impl_ || impl_->stopping.exchange(true)) return;
  ::shutdown(impl_->acceptor.native_handle(), SHUT_RDWR);
  if (impl_->accept_thread.joinable()) impl_->accept_thread.join();
  DropConnections();
  std::vector<Impl::Connection> threads;
  {
    std::lock_guard lock(impl_->mu);
    threads.swap(impl_->threads);
  }
  for (auto& c : threads) c.thread.join();
  beast::error_code ec;
  impl_->acceptor.close(ec);
}

}  // namespace demian::rollout
