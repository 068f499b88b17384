#include "serve/openpi_server.h"

#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <iterator>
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

namespace demian::serve {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct OpenpiServer::Impl {
  OpenpiServerOptions options;
  SessionFactory factory;
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  uint16_t port = 0;
  std::thread accept_thread;
  std::atomic<bool> stopping{false};
  std::atomic<int64_t> answered{0};

  mutable std::mutex mu;
  // Connection threads; those whose connection ended are joined at the next accept, so a long
  // evaluation (one connection per episode) does not pile up finished threads.
  struct Connection {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::vector<Connection> threads;
  std::map<int64_t, int> open_fds;  // connection -> descriptor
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
      for (auto& c : finished) c.thread.join();  // already ended: joins at once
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
    if (ec) return;
    std::unique_ptr<OpenpiSession> session = factory(id);
    ws->binary(true);
    ws->write(net::buffer(options.metadata), ec);
    while (!ec && !stopping) {
      beast::flat_buffer in;
      ws->read(in, ec);
      if (ec) return;
      std::string_view frame(static_cast<const char*>(in.data().data()), in.data().size());
      Result<std::string> reply =
          ws->got_binary() ? session->Answer(frame)
                           : Result<std::string>(Status::InvalidArgument("expected a binary msgpack frame, got a text frame"));
      if (options.latency.count() > 0) std::this_thread::sleep_for(options.latency);
      if (!reply.ok()) {
        spdlog::warn("{}: request on connection {} rejected: {}", options.name, id, reply.status().ToString());
        std::string msg = "Traceback (most recent call last):\n  " + options.name + ": " + reply.status().ToString() + "\n";
        ws->text(true);
        ws->write(net::buffer(msg), ec);
        ws->close(websocket::close_reason(websocket::close_code::internal_error, "Internal server error"), ec);
        return;
      }
      ++answered;
      ws->binary(true);
      ws->write(net::buffer(*reply), ec);
    }
  }
};

OpenpiServer::OpenpiServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OpenpiServer::~OpenpiServer() { Stop(); }

Result<std::unique_ptr<OpenpiServer>> OpenpiServer::Start(const OpenpiServerOptions& options, SessionFactory factory) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->factory = std::move(factory);
  beast::error_code ec;
  auto address = net::ip::make_address(options.host, ec);
  if (ec) return Status::InvalidArgument("host '" + options.host + "' is not an IP address");
  tcp::endpoint ep(address, options.port);
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    return Status::Io(options.name + " cannot listen on " + options.host + ":" + std::to_string(options.port) + ": " +
                      ec.message());
  impl->port = impl->acceptor.local_endpoint().port();
  impl->accept_thread = std::thread([p = impl.get()] { p->AcceptLoop(); });
  return std::unique_ptr<OpenpiServer>(new OpenpiServer(std::move(impl)));
}

uint16_t OpenpiServer::port() const { return impl_->port; }
std::string OpenpiServer::url() const { return "ws://127.0.0.1:" + std::to_string(impl_->port); }
int64_t OpenpiServer::answered() const { return impl_->answered; }
int64_t OpenpiServer::connections() const {
  std::lock_guard lock(impl_->mu);
  return impl_->connections;
}

void OpenpiServer::DropConnections() {
  std::lock_guard lock(impl_->mu);
  // shutdown() (not close) wakes the blocked reads and leaves the descriptor to its owner thread.
  for (const auto& [id, fd] : impl_->open_fds) ::shutdown(fd, SHUT_RDWR);
}

bool OpenpiServer::DropConnection(int64_t connection) {
  std::lock_guard lock(impl_->mu);
  auto it = impl_->open_fds.find(connection);
  if (it == impl_->open_fds.end()) return false;
  ::shutdown(it->second, SHUT_RDWR);
  return true;
}

void OpenpiServer::Stop() {
  if (!impl_ || impl_->stopping.exchange(true)) return;
  ::shutdown(impl_->acceptor.native_handle(), SHUT_RDWR);  // wakes the blocking accept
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

}  // namespace demian::serve
