#include "serve/openpi_client.h"

#include <sys/socket.h>

#include <algorithm>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include "serve/openpi_codec.h"
#include "serve/proxy.h"

namespace demian::serve {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct OpenpiClient::Impl {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  beast::flat_buffer buf;
};

OpenpiClient::OpenpiClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OpenpiClient::~OpenpiClient() { Close(); }

Result<std::unique_ptr<OpenpiClient>> OpenpiClient::Connect(const std::string& url, const Options& options) {
  DEMIAN_ASSIGN_OR_RETURN(WsUrl u, ParseWsUrl(url));
  auto impl = std::make_unique<Impl>();
  beast::error_code ec;
  tcp::resolver resolver(impl->ioc);
  auto results = resolver.resolve(u.host, u.port, ec);
  if (ec) return Status::Unavailable("cannot resolve " + url + ": " + ec.message());
  net::connect(impl->ws.next_layer(), results, ec);
  if (ec) return Status::Unavailable("cannot connect to " + url + ": " + ec.message());
  impl->ws.next_layer().set_option(tcp::no_delay(true), ec);
  impl->ws.read_message_max(options.max_frame_bytes);
  impl->ws.auto_fragment(false);
  impl->ws.write_buffer_bytes(1 << 20);
  std::string key = options.api_key;
  impl->ws.set_option(websocket::stream_base::decorator([key](websocket::request_type& req) {
    if (!key.empty()) req.set(beast::http::field::authorization, "Api-Key " + key);
  }));
  // The asynchronous handshake, run to completion here: Beast 1.74's synchronous handshake
  // leaves the response empty when the server declines the upgrade, so a 401 would be lost.
  websocket::response_type res;
  impl->ws.async_handshake(res, u.host + ":" + u.port, u.path, [&ec](beast::error_code e) { ec = e; });
  impl->ioc.run();
  impl->ioc.restart();
  if (ec) {
    std::string why = "websocket handshake with " + url + " failed: " + ec.message();
    if (ec == websocket::error::upgrade_declined) {
      why += " (HTTP " + std::to_string(res.result_int()) + " " + std::string(res.reason());
      std::string body = res.body().substr(0, 200);
      while (!body.empty() && (body.back() == '\n' || body.back() == '\r')) body.pop_back();
      if (!body.empty()) why += ": " + body;
      why += ")";
    }
    return Status::Unavailable(why);
  }
  impl->ws.read(impl->buf, ec);
  if (ec) return Status::Unavailable("no metadata frame from " + url + ": " + ec.message());
  auto client = std::unique_ptr<OpenpiClient>(new OpenpiClient(std::move(impl)));
  client->fd_ = client->impl_->ws.next_layer().native_handle();
  client->metadata_ = beast::buffers_to_string(client->impl_->buf.data());
  if (!client->impl_->ws.got_binary()) {
    beast::flat_buffer rest;
    client->impl_->ws.read(rest, ec);
    int code = ec == websocket::error::closed ? client->impl_->ws.reason().code : 0;
    return Status::Unavailable("server at " + url + " sent an error (close code " + std::to_string(code) +
                               "): " + client->metadata_);
  }
  return client;
}

Result<std::string> OpenpiClient::Infer(std::string_view request) {
  auto& ws = impl_->ws;
  beast::error_code ec;
  ws.binary(true);
  ws.write(net::buffer(request.data(), request.size()), ec);
  if (ec) return Status::Unavailable("sending the request failed: " + ec.message());
  impl_->buf.clear();
  ws.read(impl_->buf, ec);
  if (ec) {
    if (ec == websocket::error::closed) close_code_ = ws.reason().code;
    return Status::Unavailable("reading the reply failed: " + ec.message());
  }
  std::string reply = beast::buffers_to_string(impl_->buf.data());
  if (!ws.got_binary()) {
    // openpi's error form: the text, then a close frame. Read on to learn the close code.
    beast::flat_buffer rest;
    ws.read(rest, ec);
    if (ec == websocket::error::closed) close_code_ = ws.reason().code;
    return Status::Unavailable("server error: " + reply);
  }
  return reply;
}

void OpenpiClient::Abort() {
  int fd = fd_.load();
  if (fd >= 0) ::shutdown(fd, SHUT_RDWR);
}

void OpenpiClient::Close() {
  if (!impl_) return;
  fd_ = -1;
  beast::error_code ec;
  if (impl_->ws.is_open()) impl_->ws.close(websocket::close_code::normal, ec);
  impl_.reset();
}

std::string MakeObservation(const std::string& prompt, int cameras, int size, int state_dim, uint32_t seed,
                            const std::vector<std::pair<std::string, bool>>& extra_bools) {
  static const char* kKeys[] = {"observation/image", "observation/wrist_image", "observation/image_2",
                                "observation/image_3"};
  msgpack::sbuffer buf(static_cast<size_t>(cameras) * size * size * 3 + 1024);
  Packer pk(buf);
  pk.pack_map(static_cast<uint32_t>(cameras + 2 + extra_bools.size()));
  std::string pixels(static_cast<size_t>(size) * size * 3, '\0');
  for (int c = 0; c < cameras; ++c) {
    // A cheap pattern that differs per camera and per seed.
    for (size_t i = 0; i < pixels.size(); i += 61) pixels[i] = static_cast<char>((i / 61 + seed * 7 + c * 31) & 0xff);
    PackStr(pk, c < 4 ? kKeys[c] : "observation/image_" + std::to_string(c));
    PackNdArray(pk, "|u1", {size, size, 3}, pixels);
  }
  std::vector<float> state(state_dim);
  for (int i = 0; i < state_dim; ++i) state[i] = 0.01f * i + 0.001f * seed;
  PackStr(pk, "observation/state");
  PackNdArray(pk, "<f4", {state_dim}, std::string_view(reinterpret_cast<const char*>(state.data()), state.size() * 4));
  PackStr(pk, "prompt");
  PackStr(pk, prompt);
  for (const auto& [k, v] : extra_bools) {
    PackStr(pk, k);
    pk.pack(v);
  }
  return std::string(buf.data(), buf.size());
}

double RobotLoopReport::max_gap_s() const {
  return gaps_s.empty() ? 0 : *std::max_element(gaps_s.begin(), gaps_s.end());
}

nlohmann::json RobotLoopReport::ToJson() const {
  auto pct = [](std::vector<double> v, double q) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    return v[static_cast<size_t>(q * (v.size() - 1) + 0.5)];
  };
  nlohmann::json changes = nlohmann::json::array();
  for (size_t i = 0; i < prompts.size(); ++i) {
    if (i == 0 || prompts[i] != prompts[i - 1]) {
      changes.push_back({{"request", i}, {"t_s", request_times_s[i]}, {"prompt", prompts[i]}});
    }
  }
  return {{"steps", step_times_s.size()},
          {"requests", infer_s.size()},
          {"period_s", period_s},
          {"first_step_delay_s", first_step_delay_s},
          {"gap_s", {{"p50", pct(gaps_s, 0.5)}, {"p99", pct(gaps_s, 0.99)}, {"max", max_gap_s()}}},
          {"infer_ms", {{"p50", pct(infer_s, 0.5) * 1000}, {"p99", pct(infer_s, 0.99) * 1000}}},
          {"prompts", prompts},
          {"prompt_changes", std::move(changes)}};
}

Result<RobotLoopReport> RunRobotLoop(const RobotLoopOptions& o) {
  if (o.rate_hz <= 0 || o.replan_steps <= 0 || o.steps <= 0) {
    return Status::InvalidArgument("robot loop needs a positive rate, replan steps and step count");
  }
  OpenpiClient::Options co;
  co.api_key = o.api_key;
  DEMIAN_ASSIGN_OR_RETURN(auto client, OpenpiClient::Connect(o.url, co));
  using Clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.rate_hz));
  RobotLoopReport r;
  r.period_s = 1.0 / o.rate_hz;
  auto seconds = [](Clock::duration d) { return std::chrono::duration<double>(d).count(); };
  Clock::time_point start{}, last_exec{};
  int request = 0;
  for (int step = 0; step < o.steps; ++step) {
    if (step % o.replan_steps == 0) {
      std::vector<std::pair<std::string, bool>> extra;
      if (!o.trigger_key.empty()) extra.push_back({o.trigger_key, o.trigger_requests.count(request) > 0});
      if (o.reset_requests.count(request)) extra.push_back({"demian/reset", true});
      std::string obs = MakeObservation(o.prompt, o.cameras, o.image_size, o.state_dim, request, extra);
      auto t0 = Clock::now();
      if (request == 0) start = t0;
      auto reply = client->Infer(obs);
      if (!reply.ok()) return reply.status().WithContext("request " + std::to_string(request));
      r.infer_s.push_back(seconds(Clock::now() - t0));
      r.request_times_s.push_back(seconds(t0 - start));
      std::string echoed;
      auto entries = ScanMap(*reply);
      if (entries.ok()) {
        int k = FindKey(*reply, *entries, "demian_fake/prompt");
        if (k >= 0) {
          auto s = DecodeStr((*entries)[k].value.In(*reply));
          if (s.ok()) echoed = std::string(*s);
        }
      }
      r.prompts.push_back(std::move(echoed));
      ++request;
    }
    if (step > 0) std::this_thread::sleep_until(last_exec + period);
    auto exec = Clock::now();  // "execute" the action
    r.step_times_s.push_back(seconds(exec - start));
    if (step == 0) r.first_step_delay_s = seconds(exec - start);
    if (step > 0) r.gaps_s.push_back(seconds(exec - last_exec));
    last_exec = exec;
  }
  client->Close();
  return r;
}

}  // namespace demian::serve
