#include "testing/fake_policy_server.h"

#include <sys/socket.h>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <optional>
#include <map>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "serve/openpi_codec.h"

namespace demian::serve {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

void PackJson(Packer& pk, const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::object:
      pk.pack_map(static_cast<uint32_t>(j.size()));
      for (auto it = j.begin(); it != j.end(); ++it) {
        PackStr(pk, it.key());
        PackJson(pk, it.value());
      }
      break;
    case nlohmann::json::value_t::array:
      pk.pack_array(static_cast<uint32_t>(j.size()));
      for (const auto& v : j) PackJson(pk, v);
      break;
    case nlohmann::json::value_t::string: PackStr(pk, j.get<std::string>()); break;
    case nlohmann::json::value_t::boolean: pk.pack(j.get<bool>()); break;
    case nlohmann::json::value_t::number_integer: pk.pack_int64(j.get<int64_t>()); break;
    case nlohmann::json::value_t::number_unsigned: pk.pack_uint64(j.get<uint64_t>()); break;
    case nlohmann::json::value_t::number_float: pk.pack_double(j.get<double>()); break;
    default: pk.pack_nil(); break;
  }
}

}  // namespace

struct FakePolicyServer::Impl {
  FakePolicyOptions options;
  std::string metadata;
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  uint16_t port = 0;
  std::thread accept_thread;
  std::atomic<bool> stopping{false};

  mutable std::mutex mu;
  std::vector<std::thread> threads;
  std::map<int64_t, int> open_fds;  // connection -> descriptor
  std::vector<ReceivedRequest> requests;
  std::string last_request, last_reply;
  int64_t connections = 0;
  std::FILE* log = nullptr;

  void AcceptLoop() {
    while (!stopping) {
      beast::error_code ec;
      tcp::socket socket(ioc);
      acceptor.accept(socket, ec);
      if (ec || stopping) break;
      std::lock_guard lock(mu);
      int64_t id = ++connections;
      open_fds[id] = socket.native_handle();
      threads.emplace_back([this, id, s = std::move(socket)]() mutable { Serve(id, std::move(s)); });
    }
  }

  void Serve(int64_t id, tcp::socket socket) {
    std::optional<websocket::stream<tcp::socket>> ws;
    // Declared after the socket and the stream, so it runs before they close the descriptor:
    // DropConnections must never shut down a descriptor number that was reused.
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
    if (!ec) ServeWebsocket(id, *ws);
  }

  void ServeWebsocket(int64_t id, websocket::stream<tcp::socket>& ws) {
    beast::error_code ec;
    ws.binary(true);
    ws.write(net::buffer(metadata), ec);
    for (int64_t index = 0; !ec; ++index) {
      beast::flat_buffer buf;
      ws.read(buf, ec);
      if (ec) return;
      auto received = std::chrono::steady_clock::now();
      std::string frame = beast::buffers_to_string(buf.data());
      auto parsed = ParseRequest(frame, "");
      if (!parsed.ok() || !ws.got_binary()) {
        std::string msg = "Traceback (most recent call last):\n  fake policy server: " +
                          (parsed.ok() ? std::string("text frame") : parsed.status().ToString()) + "\n";
        ws.text(true);
        ws.write(net::buffer(msg), ec);
        ws.close(websocket::close_reason(websocket::close_code::internal_error, "Internal server error"), ec);
        return;
      }
      ReceivedRequest r;
      r.connection = id;
      r.index = index;
      r.has_prompt = parsed->prompt_index >= 0;
      r.prompt = std::string(parsed->prompt);
      r.bytes = frame.size();
      r.received = received;
      for (const auto& e : parsed->entries) r.keys.emplace_back(e.key_text.value_or(""));
      Record(r, frame);
      if (options.latency.count() > 0) std::this_thread::sleep_for(options.latency);
      std::string reply = Reply(index, r.prompt, options.latency);
      {
        std::lock_guard lock(mu);
        last_reply = reply;
      }
      ws.binary(true);
      ws.write(net::buffer(reply), ec);
    }
  }

  void Record(const ReceivedRequest& r, const std::string& frame) {
    std::lock_guard lock(mu);
    requests.push_back(r);
    last_request = frame;
    if (log) {
      nlohmann::json j = {{"connection", r.connection}, {"request", r.index}, {"prompt", r.prompt},
                          {"bytes", r.bytes}};
      std::string line = j.dump() + "\n";
      std::fwrite(line.data(), 1, line.size(), log);
      std::fflush(log);
    }
  }

  std::string Reply(int64_t index, const std::string& prompt, std::chrono::microseconds latency) {
    msgpack::sbuffer buf;
    Packer pk(buf);
    bool done = !options.done_key.empty();
    pk.pack_map(2 + (options.echo_prompt ? 1 : 0) + (done ? 1 : 0));
    std::vector<float> actions(static_cast<size_t>(options.horizon) * options.action_dim);
    for (size_t i = 0; i < actions.size(); ++i) actions[i] = static_cast<float>(index) + 0.001f * i;
    PackStr(pk, "actions");
    PackNdArray(pk, "<f4", {options.horizon, options.action_dim},
                std::string_view(reinterpret_cast<const char*>(actions.data()), actions.size() * 4));
    PackStr(pk, "server_timing");
    pk.pack_map(1);
    PackStr(pk, "infer_ms");
    pk.pack_double(latency.count() / 1000.0);
    if (options.echo_prompt) {
      PackStr(pk, "demian_fake/prompt");
      PackStr(pk, prompt);
    }
    if (done) {
      PackStr(pk, options.done_key);
      bool fire = options.done_every > 0 && (index + 1) % options.done_every == 0;
      PackNpFloat64(pk, fire ? 1.0 : 0.0);
    }
    return std::string(buf.data(), buf.size());
  }
};

FakePolicyServer::FakePolicyServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
FakePolicyServer::~FakePolicyServer() { Stop(); }

Result<std::unique_ptr<FakePolicyServer>> FakePolicyServer::Start(const FakePolicyOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  nlohmann::json meta = nlohmann::json::parse(options.metadata_json, nullptr, false);
  if (meta.is_discarded() || !meta.is_object()) return Status::InvalidArgument("fake policy metadata must be a JSON object");
  msgpack::sbuffer mb;
  Packer pk(mb);
  PackJson(pk, meta);
  impl->metadata.assign(mb.data(), mb.size());
  if (options.horizon <= 0 || options.action_dim <= 0) return Status::InvalidArgument("horizon and action dim must be positive");
  if (!options.prompts_log.empty()) {
    impl->log = std::fopen(options.prompts_log.c_str(), "a");
    if (!impl->log) return Status::Io("cannot open " + options.prompts_log + " for appending");
  }
  beast::error_code ec;
  auto address = net::ip::make_address(options.host, ec);
  if (ec) return Status::InvalidArgument("host '" + options.host + "' is not an IP address");
  tcp::endpoint ep(address, options.port);
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return Status::Io("fake policy server cannot listen on " + options.host + ":" + std::to_string(options.port) +
                            ": " + ec.message());
  impl->port = impl->acceptor.local_endpoint().port();
  impl->accept_thread = std::thread([p = impl.get()] { p->AcceptLoop(); });
  return std::unique_ptr<FakePolicyServer>(new FakePolicyServer(std::move(impl)));
}

uint16_t FakePolicyServer::port() const { return impl_->port; }
std::string FakePolicyServer::url() const { return "ws://127.0.0.1:" + std::to_string(impl_->port); }

std::vector<ReceivedRequest> FakePolicyServer::Requests() const {
  std::lock_guard lock(impl_->mu);
  return impl_->requests;
}
std::string FakePolicyServer::LastRawRequest() const {
  std::lock_guard lock(impl_->mu);
  return impl_->last_request;
}
std::string FakePolicyServer::LastRawReply() const {
  std::lock_guard lock(impl_->mu);
  return impl_->last_reply;
}
int64_t FakePolicyServer::connections() const {
  std::lock_guard lock(impl_->mu);
  return impl_->connections;
}

void FakePolicyServer::DropConnections() {
  std::lock_guard lock(impl_->mu);
  // shutdown() (not close) wakes the blocked reads and leaves the descriptor to its owner thread.
  for (const auto& [id, fd] : impl_->open_fds) ::shutdown(fd, SHUT_RDWR);
}

bool FakePolicyServer::DropConnection(int64_t connection) {
  std::lock_guard lock(impl_->mu);
  auto it = impl_->open_fds.find(connection);
  if (it == impl_->open_fds.end()) return false;
  ::shutdown(it->second, SHUT_RDWR);
  return true;
}

void FakePolicyServer::Stop() {
  if (!impl_ || impl_->stopping.exchange(true)) return;
  ::shutdown(impl_->acceptor.native_handle(), SHUT_RDWR);  // wakes the blocking accept
  if (impl_->accept_thread.joinable()) impl_->accept_thread.join();
  DropConnections();
  std::vector<std::thread> threads;
  {
    std::lock_guard lock(impl_->mu);
    threads.swap(impl_->threads);
  }
  for (auto& t : threads) t.join();
  beast::error_code ec;
  impl_->acceptor.close(ec);
  if (impl_->log) std::fclose(impl_->log);
  impl_->log = nullptr;
}

}  // namespace demian::serve
