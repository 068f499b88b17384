#include "serve/proxy.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "common/log.h"
#include "serve/observation_images.h"
#include "serve/openpi_codec.h"
#include "serve/proxy_stats.h"

namespace demian::serve {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

Result<WsUrl> ParseWsUrl(const std::string& url) {
  std::string rest = url;
  if (rest.rfind("wss://", 0) == 0) {
    return Status::InvalidArgument("upstream '" + url + "': wss:// is not supported; use ws:// (through a TLS terminator if needed)");
  }
  if (rest.rfind("ws://", 0) == 0) rest = rest.substr(5);
  if (rest.find("://") != std::string::npos) return Status::InvalidArgument("upstream '" + url + "' must be ws://HOST:PORT");
  WsUrl out;
  auto slash = rest.find('/');
  if (slash != std::string::npos) {
    out.path = rest.substr(slash);
    rest = rest.substr(0, slash);
  }
  auto colon = rest.rfind(':');
  if (colon == std::string::npos) {
    out.host = rest;
    out.port = "80";
  } else {
    out.host = rest.substr(0, colon);
    out.port = rest.substr(colon + 1);
  }
  if (!out.host.empty() && out.host.front() == '[' && out.host.back() == ']') out.host = out.host.substr(1, out.host.size() - 2);
  if (out.host.empty() || out.port.empty() || !std::all_of(out.port.begin(), out.port.end(), ::isdigit) ||
      std::stoul(out.port) > 65535) {
    return Status::InvalidArgument("upstream '" + url + "' must be ws://HOST:PORT");
  }
  return out;
}

namespace {

using Micros = std::chrono::duration<double, std::micro>;

bool ConstantTimeEqual(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

// Everything sessions share; sessions hold it by shared_ptr so a session destroyed late (a
// handler freed with the io_context) never sees freed state.
struct Shared {
  ProxyOptions options;
  WsUrl upstream;
  std::unique_ptr<InstructionSource> source;
  std::mutex source_mu;  // guards `source` against Stop() destroying it during an Ask
  std::atomic<int64_t> next_connection{1};
  std::atomic<int> live_sessions{0};
  ProxyStats stats;
  std::atomic<bool> warned_failure{false};
};

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(std::shared_ptr<Shared> shared, tcp::socket socket)
      : shared_(std::move(shared)),
        executor_(socket.get_executor()),
        tcp_(std::move(socket)),
        resolver_(executor_),
        upstream_(executor_),
        timer_(executor_),
        id_(shared_->next_connection++) {
    shared_->live_sessions++;
    shared_->stats.Count(ProxyStats::Event::kConnection);
  }
  ~Session() { shared_->live_sessions--; }

  void Start() {
    net::dispatch(executor_, [self = shared_from_this()] { self->ReadHttp(); });
  }

  // Ends the connection at shutdown; runs on the strand.
  void Abort() {
    net::dispatch(executor_, [self = shared_from_this()] {
      self->EndEpisode("shutdown");
      self->finished_ = true;
      self->timer_.cancel();
      beast::error_code ec;
      if (self->client_ws_) beast::get_lowest_layer(*self->client_ws_).socket().close(ec);
      else self->tcp_.socket().close(ec);
      beast::get_lowest_layer(self->upstream_).socket().close(ec);
    });
  }

 private:
  const ProxyOptions& opt() const { return shared_->options; }

  // --- HTTP: health check or websocket upgrade -------------------------------------------------

  void ReadHttp() {
    parser_.emplace();
    parser_->header_limit(16 * 1024);
    parser_->body_limit(4096);
    tcp_.expires_after(opt().connect_timeout);
    http::async_read(tcp_, http_buf_, *parser_,
                     [self = shared_from_this()](beast::error_code ec, size_t) { self->OnHttp(ec); });
  }

  void OnHttp(beast::error_code ec) {
    if (ec) return;  // the peer went away before a full request: nothing to answer
    req_ = parser_->release();
    const auto t = req_.target();
    std::string target(t.data(), t.size());
    std::string path = target.substr(0, target.find('?'));
    if (!websocket::is_upgrade(req_)) {
      if (req_.method() == http::verb::get && path == "/healthz") return Respond(http::status::ok, "OK\n");
      return Respond(http::status::upgrade_required, "demian serve: this is a websocket endpoint (openpi protocol); GET /healthz for health\n");
    }
    if (!opt().api_key.empty() && !Authorized()) {
      spdlog::warn("connection {}: websocket upgrade without a valid API key, refused", id_);
      return Respond(http::status::unauthorized, "demian serve: missing or wrong API key\n");
    }
    Upgrade();
  }

  bool Authorized() const {
    const std::string& key = opt().api_key;
    auto auth = req_.find(http::field::authorization);
    if (auth != req_.end()) {
      std::string_view v(auth->value().data(), auth->value().size());
      if (v.rfind("Api-Key ", 0) == 0 && ConstantTimeEqual(v.substr(8), key)) return true;
    }
    auto bare = req_.find("Api-Key");
    if (bare != req_.end()) {
      std::string_view v(bare->value().data(), bare->value().size());
      if (ConstantTimeEqual(v, key)) return true;
    }
    return false;
  }

  void Respond(http::status status, std::string body) {
    auto res = std::make_shared<http::response<http::string_body>>(status, req_.version());
    res->set(http::field::server, "demian-serve");
    res->set(http::field::content_type, "text/plain");
    res->keep_alive(false);
    res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(tcp_, *res, [self = shared_from_this(), res](beast::error_code, size_t) {
      beast::error_code ignored;
      self->tcp_.socket().shutdown(tcp::socket::shutdown_send, ignored);
    });
  }

  void Upgrade() {
    tcp_.expires_never();
    beast::error_code ignored;
    tcp_.socket().set_option(tcp::no_delay(true), ignored);
    client_ws_.emplace(std::move(tcp_));
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.idle_timeout = websocket::stream_base::none();  // a robot may pause for long
    client_ws_->set_option(timeouts);
    client_ws_->read_message_max(0);  // enforced in ReadClientSome, to answer in openpi's form
    client_ws_->auto_fragment(false);
    client_ws_->set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "demian-serve"); }));
    client_ws_->async_accept(req_, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return;  // handshake failed: the client is not speaking websocket
      self->ConnectUpstream();
    });
  }

  // --- upstream connection -------------------------------------------------------------------

  void ConnectUpstream() {
    resolver_.async_resolve(shared_->upstream.host, shared_->upstream.port,
                            [self = shared_from_this()](beast::error_code ec, tcp::resolver::results_type results) {
                              if (ec) return self->UpstreamFailed("cannot resolve", ec);
                              auto& layer = beast::get_lowest_layer(self->upstream_);
                              layer.expires_after(self->opt().connect_timeout);
                              layer.async_connect(results, [self](beast::error_code ec, const tcp::endpoint&) {
                                if (ec) return self->UpstreamFailed("cannot connect to", ec);
                                self->HandshakeUpstream();
                              });
                            });
  }

  void HandshakeUpstream() {
    auto& layer = beast::get_lowest_layer(upstream_);
    beast::error_code ignored;
    layer.socket().set_option(tcp::no_delay(true), ignored);
    layer.expires_never();
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::client);
    timeouts.handshake_timeout = opt().connect_timeout;
    timeouts.idle_timeout = websocket::stream_base::none();  // the first inference may compile for minutes
    upstream_.set_option(timeouts);
    upstream_.read_message_max(opt().max_frame_bytes);
    upstream_.auto_fragment(false);
    upstream_.write_buffer_bytes(1 << 20);  // masking buffer: fewer, larger writes
    std::string key = opt().upstream_api_key;
    upstream_.set_option(websocket::stream_base::decorator([key](websocket::request_type& req) {
      req.set(http::field::user_agent, "demian-serve");
      if (!key.empty()) req.set(http::field::authorization, "Api-Key " + key);
    }));
    std::string host = shared_->upstream.host + ":" + shared_->upstream.port;
    upstream_.async_handshake(up_res_, host, shared_->upstream.path, [self = shared_from_this()](beast::error_code ec) {
      if (ec == websocket::error::upgrade_declined) {
        // Say what the upstream answered (a 401 from a policy server that wants an API key).
        self->declined_ = "it declined the upgrade (HTTP " + std::to_string(self->up_res_.result_int()) + " " +
                          std::string(self->up_res_.reason()) + ")";
      }
      if (ec) return self->UpstreamFailed("websocket handshake failed with", ec);
      self->upstream_open_ = true;
      self->up_buf_.clear();
      self->upstream_.async_read(self->up_buf_, [self](beast::error_code ec, size_t) { self->OnMetadata(ec); });
    });
  }

  void OnMetadata(beast::error_code ec) {
    if (ec) return UpstreamFailed("no metadata frame from", ec);
    if (!upstream_.got_binary()) return RelayUpstreamError();
    client_ws_->binary(true);
    client_ws_->async_write(up_buf_.data(), [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Finish("client_error");
      self->ReadClient();
    });
  }

  void UpstreamFailed(const char* what, beast::error_code ec) {
    shared_->stats.Count(ProxyStats::Event::kUpstreamFailure);
    std::string detail = ec.message();
    if (!declined_.empty()) detail = declined_;
    if (ec == websocket::error::closed) {
      detail = "it closed the connection (code " + std::to_string(upstream_.reason().code) + ")";
    }
    Status s = Status::Unavailable(std::string(what) + " upstream " + shared_->upstream.ToString() + ": " + detail);
    spdlog::warn("connection {}: {}", id_, s.message());
    FailClient(s, "upstream_error");
  }

  // The upstream sent a text frame: openpi's error form. Pass the text on and close with 1011.
  void RelayUpstreamError() {
    shared_->stats.Count(ProxyStats::Event::kUpstreamFailure);
    std::string text = beast::buffers_to_string(up_buf_.data());
    spdlog::warn("connection {}: upstream error frame ({} bytes), closing the client with 1011", id_, text.size());
    SendErrorAndClose(std::move(text), "upstream_error");
  }

  // --- client requests -----------------------------------------------------------------------

  void ReadClient() {
    if (finished_) return;
    client_buf_.clear();
    ReadClientSome();
  }

  void ReadClientSome() {
    client_ws_->async_read_some(client_buf_, 1 << 20, [self = shared_from_this()](beast::error_code ec, size_t) {
      self->OnClientRead(ec);
    });
  }

  void OnClientRead(beast::error_code ec) {
    if (ec) {
      if (ec == websocket::error::closed) return Finish("disconnect");
      return Finish("client_error");
    }
    if (client_buf_.size() > opt().max_frame_bytes) {
      CountBadRequest();
      return FailClient(Status::InvalidArgument("request frame exceeds the limit of " +
                                                std::to_string(opt().max_frame_bytes) + " bytes (--max-frame-bytes)"),
                        "bad_request");
    }
    if (!client_ws_->is_message_done()) return ReadClientSome();
    OnClientMessage();
  }

  void CountBadRequest() { shared_->stats.Count(ProxyStats::Event::kBadRequest); }

  void OnClientMessage() {
    t_read_ = Clock::now();
    const int64_t n = episode_ ? episode_->requests() : 0;
    if (!client_ws_->got_binary()) {
      CountBadRequest();
      return FailClient(Status::Corrupt("request " + std::to_string(n) + ": expected a binary msgpack frame, got a text frame"),
                        "bad_request");
    }
    frame_ = std::string_view(static_cast<const char*>(client_buf_.data().data()), client_buf_.size());
    auto parsed = ParseRequest(frame_, opt().reset_key);
    if (!parsed.ok()) {
      CountBadRequest();
      return FailClient(parsed.status().WithContext("request " + std::to_string(n)), "bad_request");
    }
    request_ = std::move(parsed).value();
    std::optional<bool> trigger;
    const std::string& tkey = opt().episode.trigger.observation_key;
    if (!tkey.empty()) {
      int idx = FindKey(frame_, request_.entries, tkey);
      if (idx >= 0) {
        auto v = DecodeScalar(request_.entries[idx].value.In(frame_));
        if (!v.ok()) {
          CountBadRequest();
          return FailClient(Status::Corrupt("request " + std::to_string(n) + ": observation key \"" + tkey +
                                            "\" must be a bool or number"),
                            "bad_request");
        }
        trigger = *v != 0;
      }
    }
    std::string task(request_.prompt);
    if (!episode_) {
      StartEpisode(task);
    } else if (request_.reset) {
      EndEpisode("reset");
      StartEpisode(task);
    } else if (task != episode_->task()) {
      EndEpisode("prompt_change");
      StartEpisode(task);
    }
    if (auto ask = episode_->BeginRequest(t_read_, trigger)) AskInstructor(*ask);
    t_decided_ = Clock::now();
    if (episode_->MustWait()) {
      waiting_ = true;  // resumed by OnAnswer or the timeout
      // No read or write is pending while we wait, and the instructor and timer callbacks hold
      // only weak references: keep the session alive until Resume().
      hold_ = shared_from_this();
      return;
    }
    Forward();
  }

  void StartEpisode(const std::string& task) {
    EpisodeConfig cfg = opt().episode;
    cfg.phases = &opt().phases;
    episode_.emplace(cfg, id_, episode_count_++, task, Clock::now());
    if (request_.prompt_index < 0 && !warned_no_prompt_) {
      warned_no_prompt_ = true;
      spdlog::warn("connection {}: observation has no \"prompt\" key; the instructor sees an empty task", id_);
    }
  }

  void EndEpisode(const std::string& reason) {
    if (!episode_) return;
    if (episode_->requests() > 0) shared_->stats.WriteEpisode(*episode_, reason);
    episode_.reset();
  }

  // --- the instructor ------------------------------------------------------------------------

  void AskInstructor(const AskRequest& ask) {
    InstructorInput input;
    input.task = ask.task;
    input.phase = ask.phase;
    input.phase_count = ask.phase_count;
    input.images = ImagesOf();
    const int64_t episode = episode_count_ - 1;
    const int ask_id = ask.ask_id;
    shared_->stats.Count(ProxyStats::Event::kAsked);
    std::weak_ptr<Session> weak = shared_from_this();
    auto ex = executor_;
    {
      std::lock_guard lock(shared_->source_mu);
      if (!shared_->source) {
        // Mode off never asks; a missing source here means Stop() is under way.
        return;
      }
      shared_->source->Ask(std::move(input), [weak, ex, episode, ask_id](InstructorAnswer answer) {
        net::post(ex, [weak, episode, ask_id, answer = std::move(answer)]() mutable {
          if (auto self = weak.lock()) self->OnAnswer(episode, ask_id, std::move(answer));
        });
      });
    }
    timer_.expires_after(opt().instructor_timeout);
    timer_.async_wait([weak, episode, ask_id](beast::error_code ec) {
      if (ec) return;  // cancelled: answered, or a newer question replaced it
      if (auto self = weak.lock()) self->OnTimeout(episode, ask_id);
    });
  }

  std::vector<Image> ImagesOf() {
    return ObservationImages(frame_, request_.entries, opt().image_keys,
                             [this](const std::string& msg) { WarnOnce(msg); });
  }

  void WarnOnce(const std::string& msg) {
    if (warned_.insert(msg).second) spdlog::warn("connection {}: {}", id_, msg);
  }

  void OnAnswer(int64_t episode, int ask_id, InstructorAnswer answer) {
    const bool current = episode_ && episode == episode_count_ - 1;
    const bool accepted = current && episode_->OnAnswer(ask_id, answer, Clock::now());
    using Event = ProxyStats::Event;
    Event outcome = Event::kAbstained;
    if (!accepted) {
      outcome = Event::kLate;
    } else if (!answer.ok()) {
      outcome = Event::kFailed;
    } else if (answer->has_value() && !(*answer)->empty()) {
      outcome = Event::kAnswered;
    }
    shared_->stats.Count(outcome);
    if (accepted && !answer.ok()) {
      if (!shared_->warned_failure.exchange(true)) {
        spdlog::warn("instructor failed, keeping the task prompt (logged once; see the metrics): {}",
                     answer.status().ToString());
      } else {
        spdlog::debug("connection {}: instructor failed: {}", id_, answer.status().ToString());
      }
    }
    if (accepted) timer_.cancel();
    Resume();
  }

  void OnTimeout(int64_t episode, int ask_id) {
    if (!episode_ || episode != episode_count_ - 1) return;
    if (episode_->OnAskTimeout(ask_id, Clock::now())) {
      shared_->stats.Count(ProxyStats::Event::kTimedOut);
      if (!shared_->warned_failure.exchange(true)) {
        spdlog::warn("instructor did not answer within {} ms, keeping the task prompt (logged once)",
                     opt().instructor_timeout.count());
      }
    }
    Resume();
  }

  void Resume() {
    if (waiting_ && episode_ && !episode_->MustWait()) {
      waiting_ = false;
      auto keep = std::move(hold_);  // Forward() starts I/O that owns the session from here on
      Forward();
    }
  }

  // --- relaying --------------------------------------------------------------------------------

  void Forward() {
    if (finished_) return;
    t_forward_ = Clock::now();
    std::string prompt = episode_->PromptToSend();
    std::optional<std::string> new_prompt;
    if (prompt != request_.prompt) new_prompt = std::move(prompt);
    out_ = SpliceRequest(frame_, request_, new_prompt);
    episode_->OnForwarded(t_forward_);
    out_buffers_.clear();
    for (auto piece : out_.pieces()) out_buffers_.emplace_back(piece.data(), piece.size());
    upstream_.binary(true);
    upstream_.async_write(out_buffers_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->UpstreamFailed("cannot send the request to", ec);
      self->t_written_ = Clock::now();
      self->up_buf_.clear();
      self->upstream_.async_read(self->up_buf_, [self](beast::error_code ec, size_t) { self->OnUpstreamReply(ec); });
    });
  }

  void OnUpstreamReply(beast::error_code ec) {
    if (ec) {
      if (ec == websocket::error::message_too_big) {
        return FailClient(Status::Unavailable("upstream reply exceeds the limit of " +
                                              std::to_string(opt().max_frame_bytes) + " bytes (--max-frame-bytes)"),
                          "upstream_error");
      }
      return UpstreamFailed("lost the connection to", ec);
    }
    t_reply_ = Clock::now();
    if (!upstream_.got_binary()) return RelayUpstreamError();
    std::optional<int64_t> horizon;
    std::optional<double> done;
    const std::string& done_key = opt().episode.trigger.done_key;
    if (opt().episode.replan_steps <= 0 || !done_key.empty()) {
      std::string_view reply(static_cast<const char*>(up_buf_.data().data()), up_buf_.size());
      auto entries = ScanMap(reply);
      if (entries.ok()) {
        int a = FindKey(reply, *entries, "actions");
        if (a >= 0) {
          auto arr = DecodeNdArray((*entries)[a].value.In(reply));
          if (arr.ok() && !arr->shape.empty()) horizon = arr->shape[0];
        }
        if (!done_key.empty()) {
          int d = FindKey(reply, *entries, done_key);
          if (d >= 0) {
            auto v = DecodeScalar((*entries)[d].value.In(reply));
            if (v.ok()) done = *v;
            else WarnOnce("reply key \"" + done_key + "\" is not a number: " + v.status().message());
          }
        }
      } else {
        WarnOnce("a policy reply is not a msgpack map (" + entries.status().message() + "); relayed as is");
      }
    }
    episode_->OnReply(horizon, done);
    client_ws_->binary(true);
    client_ws_->async_write(up_buf_.data(), [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Finish("client_error");
      auto now = Clock::now();
      double us = Micros(self->t_decided_ - self->t_read_).count() + Micros(self->t_written_ - self->t_forward_).count() +
                  Micros(now - self->t_reply_).count();
      if (self->episode_) self->episode_->RecordOverhead(us);
      self->shared_->stats.RecordOverhead(us);
      self->ReadClient();
    });
  }

  // --- ending --------------------------------------------------------------------------------

  void FailClient(const Status& status, const std::string& reason) {
    SendErrorAndClose("demian serve: " + status.ToString(), reason);
  }

  void SendErrorAndClose(std::string text, const std::string& reason) {
    if (finished_) return;
    finished_ = true;
    EndEpisode(reason);
    timer_.cancel();
    CloseUpstream();
    if (!client_ws_ || !client_ws_->is_open()) return;
    error_text_ = std::move(text);
    client_ws_->text(true);
    client_ws_->async_write(net::buffer(error_text_), [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return;
      self->client_ws_->async_close(
          websocket::close_reason(websocket::close_code::internal_error, "Internal server error. Message in previous frame."),
          [self](beast::error_code) {});
    });
  }

  void Finish(const std::string& reason) {
    if (finished_) return;
    finished_ = true;
    EndEpisode(reason);
    timer_.cancel();
    CloseUpstream();
  }

  void CloseUpstream() {
    if (upstream_open_ && upstream_.is_open()) {
      upstream_open_ = false;
      upstream_.async_close(websocket::close_code::normal, [self = shared_from_this()](beast::error_code) {});
    } else {
      beast::error_code ec;
      resolver_.cancel();
      beast::get_lowest_layer(upstream_).socket().close(ec);
    }
  }

  std::shared_ptr<Shared> shared_;
  net::any_io_executor executor_;  // the connection's strand
  beast::tcp_stream tcp_;          // until the upgrade
  tcp::resolver resolver_;
  websocket::stream<beast::tcp_stream> upstream_;
  net::steady_timer timer_;
  const int64_t id_;

  beast::flat_buffer http_buf_;
  std::optional<http::request_parser<http::string_body>> parser_;
  http::request<http::string_body> req_;
  std::optional<websocket::stream<beast::tcp_stream>> client_ws_;
  bool upstream_open_ = false;
  websocket::response_type up_res_;  // the upstream's handshake answer (kept for error messages)
  std::string declined_;              // why the upstream declined the upgrade, if it did
  bool finished_ = false;
  bool waiting_ = false;
  std::shared_ptr<Session> hold_;  // set only while a sync request waits for the instructor
  bool warned_no_prompt_ = false;
  std::set<std::string> warned_;

  beast::flat_buffer client_buf_;
  beast::flat_buffer up_buf_;
  std::string_view frame_;
  RequestView request_;
  SplicedFrame out_;
  std::vector<net::const_buffer> out_buffers_;
  std::string error_text_;

  std::optional<Episode> episode_;
  int64_t episode_count_ = 0;
  Clock::time_point t_read_, t_decided_, t_forward_, t_written_, t_reply_;
};

}  // namespace

struct Proxy::Impl {
  net::io_context ioc;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> work;
  tcp::acceptor acceptor{ioc};
  std::shared_ptr<Shared> shared;
  std::vector<std::thread> threads;
  std::mutex sessions_mu;
  std::vector<std::weak_ptr<Session>> sessions;
  std::atomic<bool> stopped{false};
  uint16_t port = 0;

  void Accept() {
    acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (ec == net::error::operation_aborted || stopped) return;
        spdlog::warn("accept failed: {}", ec.message());
      } else {
        auto s = std::make_shared<Session>(shared, std::move(socket));
        {
          std::lock_guard lock(sessions_mu);
          sessions.erase(std::remove_if(sessions.begin(), sessions.end(), [](auto& w) { return w.expired(); }),
                         sessions.end());
          sessions.push_back(s);
        }
        s->Start();
      }
      Accept();
    });
  }
};

Proxy::Proxy(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Result<std::unique_ptr<Proxy>> Proxy::Start(ProxyOptions options, std::unique_ptr<InstructionSource> source) {
  auto impl = std::make_unique<Impl>();
  auto shared = std::make_shared<Shared>();
  DEMIAN_ASSIGN_OR_RETURN(shared->upstream, ParseWsUrl(options.upstream));
  if (options.threads < 1 || options.threads > 64) return Status::InvalidArgument("--threads must be in 1..64");
  if (options.max_frame_bytes < 1024) return Status::InvalidArgument("--max-frame-bytes must be at least 1024");
  if (options.episode.mode != InjectionMode::kOff && !source) {
    return Status::InvalidArgument(std::string("mode ") + ToString(options.episode.mode) + " needs an instructor");
  }
  if (options.episode.composite == CompositeMode::kDynamicInstructor && options.episode.mode == InjectionMode::kOff) {
    return Status::InvalidArgument("--composite dynamic-instructor needs an instructor (--mode async or sync)");
  }
  if (!options.metrics_path.empty()) DEMIAN_RETURN_IF_ERROR(shared->stats.OpenMetrics(options.metrics_path));
  shared->source = std::move(source);
  shared->options = std::move(options);
  impl->shared = shared;

  beast::error_code ec;
  auto address = net::ip::make_address(shared->options.listen_host, ec);
  if (ec) return Status::InvalidArgument("--listen host '" + shared->options.listen_host + "' is not an IP address");
  tcp::endpoint endpoint(address, shared->options.listen_port);
  impl->acceptor.open(endpoint.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(endpoint, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    return Status::Io("cannot listen on " + shared->options.listen_host + ":" +
                      std::to_string(shared->options.listen_port) + ": " + ec.message());
  }
  impl->port = impl->acceptor.local_endpoint().port();
  impl->work.emplace(net::make_work_guard(impl->ioc));
  impl->Accept();
  for (int i = 0; i < shared->options.threads; ++i) {
    impl->threads.emplace_back([ioc = &impl->ioc] { ioc->run(); });
  }
  return std::unique_ptr<Proxy>(new Proxy(std::move(impl)));
}

Proxy::~Proxy() { Stop(); }

uint16_t Proxy::port() const { return impl_->port; }

void Proxy::Stop() {
  if (impl_->stopped.exchange(true)) return;
  net::post(impl_->ioc, [impl = impl_.get()] {
    beast::error_code ec;
    impl->acceptor.close(ec);
  });
  {
    std::lock_guard lock(impl_->sessions_mu);
    for (auto& w : impl_->sessions) {
      if (auto s = w.lock()) s->Abort();
    }
  }
  // Let the aborted sessions drain (their sockets are closed, so handlers finish promptly).
  impl_->work.reset();
  auto deadline = Clock::now() + std::chrono::seconds(2);
  while (impl_->shared->live_sessions > 0 && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  impl_->ioc.stop();
  for (auto& t : impl_->threads) t.join();
  impl_->threads.clear();
  {
    std::lock_guard lock(impl_->shared->source_mu);
    impl_->shared->source.reset();  // drops answers still pending
  }
  impl_->shared->stats.CloseMetrics();
}

nlohmann::json Proxy::Summary() const {
  const Shared& s = *impl_->shared;
  return s.stats.Summary(s.options.episode.mode);
}

}  // namespace demian::serve
