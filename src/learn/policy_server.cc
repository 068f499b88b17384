#include "learn/policy_server.h"

#include <sys/socket.h>

#include <atomic>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <spdlog/spdlog.h>

#include "serve/openpi_codec.h"

namespace demian::learn {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using serve::Packer;
using serve::PackStr;

namespace {

std::string Metadata(const Policy& policy) {
  const auto& m = policy.meta();
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(8);
  PackStr(pk, "policy");
  PackStr(pk, "demian-vla");
  PackStr(pk, "step");
  pk.pack_int64(policy.step());
  PackStr(pk, "action_horizon");
  pk.pack_int(m.model.horizon);
  PackStr(pk, "action_dim");
  pk.pack_int(m.model.action_dim);
  PackStr(pk, "state_dim");
  pk.pack_int(m.model.state_dim);
  PackStr(pk, "image_size");
  pk.pack_int(m.model.image_size);
  PackStr(pk, "image_keys");
  pk.pack_array(static_cast<uint32_t>(m.observation_keys.size()));
  for (const auto& k : m.observation_keys) PackStr(pk, k);
  PackStr(pk, "state_key");
  PackStr(pk, m.state_key);
  return std::string(buf.data(), buf.size());
}

struct Parsed {
  Observation observation;
  bool attention = false;
};

Result<Parsed> ParseObservation(std::string_view frame, const CheckpointMeta& meta) {
  DEMIAN_ASSIGN_OR_RETURN(auto entries, serve::ScanMap(frame));
  Parsed p;
  for (const auto& key : meta.observation_keys) {
    int i = serve::FindKey(frame, entries, key);
    if (i < 0) return Status::InvalidArgument("observation has no '" + key + "' image");
    auto arr = serve::DecodeNdArray(entries[static_cast<size_t>(i)].value.In(frame));
    if (!arr.ok()) return arr.status().WithContext(key);
    auto img = serve::ImageFromNdArray(*arr);
    if (!img.ok()) return img.status().WithContext(key);
    p.observation.images.push_back(std::move(*img));
  }
  int s = serve::FindKey(frame, entries, meta.state_key);
  if (s < 0) return Status::InvalidArgument("observation has no '" + meta.state_key + "'");
  auto st = serve::DecodeNdArray(entries[static_cast<size_t>(s)].value.In(frame));
  if (!st.ok()) return st.status().WithContext(meta.state_key);
  if (st->dtype.size() < 2 || (st->dtype[1] != 'f' && st->dtype[1] != 'i' && st->dtype[1] != 'u'))
    return Status::InvalidArgument(meta.state_key + ": dtype " + st->dtype + " is not numeric");
  for (int64_t k = 0; k < st->elements(); ++k)
    p.observation.state.push_back(static_cast<float>(serve::NdArrayElement(*st, k)));
  int pr = serve::FindKey(frame, entries, "prompt");
  if (pr >= 0) {
    auto text = serve::DecodeStr(entries[static_cast<size_t>(pr)].value.In(frame));
    if (!text.ok()) return Status::InvalidArgument("'prompt' is not a string");
    p.observation.prompt = std::string(*text);
  }
  int at = serve::FindKey(frame, entries, "demian/attention");
  if (at >= 0) {
    auto flag = serve::DecodeScalar(entries[static_cast<size_t>(at)].value.In(frame));
    if (!flag.ok()) return Status::InvalidArgument("'demian/attention' is not a bool");
    p.attention = *flag != 0;
  }
  return p;
}

void PackFloats(Packer& pk, const std::vector<float>& v, const std::vector<int64_t>& shape) {
  serve::PackNdArray(pk, "<f4", shape,
                     std::string_view(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
}

std::string Reply(const PolicyOutput& out, const std::string& prompt) {
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(out.has_attention ? 5 : 4);
  PackStr(pk, "actions");
  PackFloats(pk, out.actions, {out.horizon, out.action_dim});
  PackStr(pk, "demian/prompt");
  PackStr(pk, prompt);
  for (const char* timing : {"policy_timing", "server_timing"}) {
    PackStr(pk, timing);
    pk.pack_map(1);
    PackStr(pk, "infer_ms");
    pk.pack_double(out.infer_ms);
  }
  if (out.has_attention) {
    const auto& a = out.attention;
    PackStr(pk, "demian/attention");
    pk.pack_map(6);
    PackStr(pk, "tokens");
    pk.pack_array(static_cast<uint32_t>(a.tokens.size()));
    for (const auto& t : a.tokens) PackStr(pk, t);
    PackStr(pk, "kinds");
    pk.pack_array(static_cast<uint32_t>(a.kinds.size()));
    for (const auto& t : a.kinds) PackStr(pk, t);
    PackStr(pk, "layers");
    pk.pack_int(a.layers);
    PackStr(pk, "heads");
    pk.pack_int(a.heads);
    PackStr(pk, "mean");
    PackFloats(pk, a.mean, {static_cast<int64_t>(a.mean.size())});
    PackStr(pk, "per_head");
    PackFloats(pk, a.per_head, {a.layers, a.heads, static_cast<int64_t>(a.mean.size())});
  }
  return std::string(buf.data(), buf.size());
}

}  // namespace

struct PolicyServer::Impl {
  Policy* policy = nullptr;
  PolicyServerOptions options;
  std::string metadata;
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  uint16_t port = 0;
  std::thread accept_thread;
  std::atomic<bool> stopping{false};
  std::atomic<int64_t> answered{0};
  std::mutex mu;
  std::map<int64_t, std::thread> threads;
  std::vector<int64_t> finished;  // connections whose thread has ended, to be joined
  std::map<int64_t, int> open_fds;
  int64_t connections = 0;

  void AcceptLoop() {
    while (!stopping) {
      beast::error_code ec;
      tcp::socket socket(ioc);
      acceptor.accept(socket, ec);
      if (ec || stopping) break;
      std::vector<std::thread> done;
      std::lock_guard lock(mu);
      for (int64_t f : finished) {
        done.push_back(std::move(threads[f]));
        threads.erase(f);
      }
      finished.clear();
      for (auto& t : done) t.join();  // already ended: joins at once
      int64_t id = ++connections;
      open_fds[id] = socket.native_handle();
      threads[id] = std::thread([this, id, s = std::move(socket)]() mutable { Serve(id, std::move(s)); });
    }
  }

  void Serve(int64_t id, tcp::socket socket) {
    std::optional<websocket::stream<tcp::socket>> ws;
    struct Forget {  // runs before the socket closes, so Stop never shuts down a reused descriptor
      Impl* impl;
      int64_t id;
      ~Forget() {
        std::lock_guard lock(impl->mu);
        impl->open_fds.erase(id);
        impl->finished.push_back(id);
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
    ws->accept(req, ec);
    if (ec) return;
    ws->binary(true);
    ws->write(net::buffer(metadata), ec);
    while (!ec) {
      beast::flat_buffer in;
      ws->read(in, ec);
      if (ec) return;
      std::string frame = beast::buffers_to_string(in.data());
      Status error;
      std::string reply;
      if (!ws->got_binary()) {
        error = Status::InvalidArgument("expected a binary msgpack frame, got a text frame");
      } else {
        auto parsed = ParseObservation(frame, policy->meta());
        if (!parsed.ok()) {
          error = parsed.status();
        } else {
          auto out = policy->Infer(parsed->observation, parsed->attention);
          if (!out.ok()) error = out.status();
          else reply = Reply(*out, parsed->observation.prompt);
        }
      }
      if (!error.ok()) {
        // openpi's form: the traceback as a text frame, then close 1011.
        spdlog::warn("policy request on connection {} rejected: {}", id, error.ToString());
        std::string msg = "Traceback (most recent call last):\n  demian policy: " + error.ToString() + "\n";
        ws->text(true);
        ws->write(net::buffer(msg), ec);
        ws->close(websocket::close_reason(websocket::close_code::internal_error, "Internal server error"), ec);
        return;
      }
      ++answered;
      ws->binary(true);
      ws->write(net::buffer(reply), ec);
    }
  }
};

PolicyServer::PolicyServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PolicyServer::~PolicyServer() { Stop(); }
uint16_t PolicyServer::port() const { return impl_->port; }
int64_t PolicyServer::requests() const { return impl_->answered; }

Result<std::unique_ptr<PolicyServer>> PolicyServer::Start(Policy& policy, const PolicyServerOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->policy = &policy;
  impl->options = options;
  impl->metadata = Metadata(policy);
  beast::error_code ec;
  auto address = net::ip::make_address(options.host, ec);
  if (ec) return Status::InvalidArgument("host '" + options.host + "' is not an IP address");
  tcp::endpoint ep(address, options.port);
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return Status::Io("cannot listen on " + options.host + ":" + std::to_string(options.port) + ": " + ec.message());
  impl->port = impl->acceptor.local_endpoint().port();
  impl->accept_thread = std::thread([p = impl.get()] { p->AcceptLoop(); });
  return std::unique_ptr<PolicyServer>(new PolicyServer(std::move(impl)));
}

void PolicyServer::Stop() {
  if (!impl_ || impl_->stopping.exchange(true)) return;
  ::shutdown(impl_->acceptor.native_handle(), SHUT_RDWR);
  if (impl_->accept_thread.joinable()) impl_->accept_thread.join();
  std::map<int64_t, std::thread> threads;
  {
    std::lock_guard lock(impl_->mu);
    for (const auto& [id, fd] : impl_->open_fds) ::shutdown(fd, SHUT_RDWR);
    threads.swap(impl_->threads);
  }
  for (auto& [id, t] : threads) t.join();
  beast::error_code ec;
  impl_->acceptor.close(ec);
}

}  // namespace demian::learn
