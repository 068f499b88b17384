#include "learned_instructor/instructor_server.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <ctime>
#include <optional>
#include <thread>
#include <utility>  // Boost 1.74's asio headers use std::exchange without including it

#include "common/base64.h"
#include "video/frames.h"

namespace demian::learned_instructor {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using nlohmann::json;

namespace {

constexpr size_t kMaxImages = 3;
constexpr size_t kMaxTaskChars = 4096;

HttpAnswer Error(int status, const std::string& message, const std::string& type, const std::string& param = "") {
  json e = {{"message", message}, {"type", type}, {"param", nullptr}, {"code", nullptr}};
  if (!param.empty()) e["param"] = param;
  return {status, json{{"error", e}}.dump()};
}

HttpAnswer Invalid(const std::string& message, const std::string& param = "") {
  return Error(400, message, "invalid_request_error", param);
}

Result<Image> DecodeDataUrl(const std::string& url) {
  static const std::string kJpeg = "data:image/jpeg;base64,", kPng = "data:image/png;base64,";
  const bool png = url.rfind(kPng, 0) == 0;
  if (!png && url.rfind(kJpeg, 0) != 0)
    return Status::InvalidArgument("image_url must be a data:image/jpeg or data:image/png base64 URL");
  auto bytes = Base64Decode(std::string_view(url).substr(png ? kPng.size() : kJpeg.size()));
  if (!bytes.ok()) return Status::InvalidArgument("image_url: not base64");
  auto img = png ? video::DecodePng(bytes->data(), bytes->size()) : video::DecodeJpeg(bytes->data(), bytes->size());
  if (!img.ok()) return Status::InvalidArgument("image_url: " + img.status().message());
  return img;
}

HttpAnswer Chat(LearnedInstructor& instructor, const InstructorServerOptions& o, const std::string& body) {
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Invalid("the body is not a JSON object");
  if (j.contains("stream") && j["stream"] != false) return Invalid("stream is not supported", "stream");
  if (j.contains("n") && j["n"] != 1) return Invalid("n must be 1", "n");
  double temperature = -1;
  if (j.contains("temperature") && !j["temperature"].is_null()) {
    if (!j["temperature"].is_number() || j["temperature"].get<double>() < 0 || j["temperature"].get<double>() > 2)
      return Invalid("temperature must be a number in [0, 2]", "temperature");
    const double t = j["temperature"].get<double>();
    temperature = t > 0 ? t : -1;  // 0 = the server's default decoding
  }
  uint64_t seed = 0;
  if (j.contains("seed") && !j["seed"].is_null()) {
    if (!j["seed"].is_number_integer()) return Invalid("seed must be an integer", "seed");
    seed = static_cast<uint64_t>(j["seed"].get<int64_t>());
  }
  if (j.contains("max_tokens") && !j["max_tokens"].is_null() &&
      (!j["max_tokens"].is_number_integer() || j["max_tokens"].get<int64_t>() < 1))
    return Invalid("max_tokens must be a positive integer", "max_tokens");
  if (!j.contains("messages") || !j["messages"].is_array() || j["messages"].empty())
    return Invalid("messages must be a non-empty list", "messages");
  const json* user = nullptr;
  for (const auto& m : j["messages"]) {
    if (!m.is_object() || !m.contains("role") || !m["role"].is_string())
      return Invalid("a message has no role", "messages");
    if (m["role"] == "user") user = &m;
  }
  if (!user) return Invalid("no user message", "messages");
  if (!user->contains("content")) return Invalid("the user message has no content", "messages");
  const json& content = (*user)["content"];
  std::string task;
  std::vector<Image> images;
  if (content.is_string()) {
    task = content.get<std::string>();
  } else if (content.is_array()) {
    for (const auto& p : content) {
      const std::string type =
          p.is_object() && p.contains("type") && p["type"].is_string() ? p["type"].get<std::string>() : "";
      if (type == "text") {
        if (!p.contains("text") || !p["text"].is_string()) return Invalid("a text part has no text", "messages");
        if (!task.empty()) task += "\n";
        task += p["text"].get<std::string>();
      } else if (type == "image_url") {
        if (images.size() == kMaxImages)
          return Invalid("at most " + std::to_string(kMaxImages) + " images per request", "messages");
        if (!p.contains("image_url") || !p["image_url"].is_object() || !p["image_url"].contains("url") ||
            !p["image_url"]["url"].is_string())
          return Invalid("an image_url part has no url", "messages");
        auto img = DecodeDataUrl(p["image_url"]["url"].get<std::string>());
        if (!img.ok()) return Invalid(img.status().message(), "messages");
        images.push_back(std::move(*img));
      } else {
        return Invalid("unsupported content part type '" + type + "'", "messages");
      }
    }
  } else {
    return Invalid("the user content must be a string or a list of parts", "messages");
  }
  if (task.empty()) return Invalid("the user message has no task text", "messages");
  if (task.size() > kMaxTaskChars)
    return Invalid("the task text is longer than " + std::to_string(kMaxTaskChars) + " characters", "messages");
  auto g = instructor.Answer(task, images, temperature, seed);
  if (!g.ok()) {
    if (g.status().code() == StatusCode::kInvalidArgument) return Invalid(g.status().message(), "messages");
    return Error(500, g.status().message(), "server_error");
  }
  static std::atomic<int64_t> counter{0};
  json reply = {
      {"id", "chatcmpl-demian-" + std::to_string(++counter)},
      {"object", "chat.completion"},
      {"created", static_cast<int64_t>(std::time(nullptr))},
      {"model", j.contains("model") && j["model"].is_string() ? j["model"].get<std::string>() : o.model},
      {"choices",
       json::array(
           {{{"index", 0}, {"message", {{"role", "assistant"}, {"content", g->text}}}, {"finish_reason", "stop"}}})},
      {"usage",
       {{"prompt_tokens", g->prompt_tokens},
        {"completion_tokens", g->completion_tokens},
        {"total_tokens", g->prompt_tokens + g->completion_tokens}}},
      {"demian", {{"infer_ms", g->ms}, {"step", instructor.step()}}}};
  return {200, reply.dump()};
}

}  // namespace

HttpAnswer HandleInstructorRequest(LearnedInstructor& instructor, const InstructorServerOptions& o,
                                   const std::string& method, const std::string& target, const std::string& body) {
  const std::string path = target.substr(0, target.find('?'));
  const bool chat = path == "/v1/chat/completions" || path == "/chat/completions";
  const bool get_route = path == "/healthz" || path == "/v1/models" || path == "/health";
  if (chat && method == "POST") return Chat(instructor, o, body);
  if (get_route && method == "GET") {
    if (path == "/v1/models")
      return {200, json{{"object", "list"},
                        {"data", json::array({{{"id", o.model}, {"object", "model"}, {"owned_by", "demian"}}})}}
                       .dump()};
    return {200, json{{"status", "ok"}, {"step", instructor.step()}}.dump()};
  }
  if (chat || get_route) return Error(405, "method " + method + " not allowed on " + path, "invalid_request_error");
  return Error(404, "no route " + method + " " + path, "not_found_error");
}

// --- network ---------------------------------------------------------------------------------

struct InstructorServer::Impl {
  LearnedInstructor* instructor = nullptr;
  InstructorServerOptions options;
  asio::io_context io{1};
  std::optional<tcp::acceptor> acceptor;
  std::thread thread;
  std::atomic<int64_t> requests{0};
  uint16_t port = 0;
  std::atomic<bool> stopped{false};
};

namespace {

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, InstructorServer::Impl& server) : stream_(std::move(socket)), server_(server) {}
  void Start() { Read(); }

 private:
  void Read() {
    parser_.emplace();
    parser_->body_limit(server_.options.max_body_bytes);
    stream_.expires_after(std::chrono::seconds(60));
    http::async_read(stream_, buffer_, *parser_,
                     [self = shared_from_this()](beast::error_code ec, size_t) { self->OnRead(ec); });
  }

  void OnRead(beast::error_code ec) {
    if (ec == http::error::body_limit) {
      HttpAnswer a =
          Error(413, "the request body is larger than " + std::to_string(server_.options.max_body_bytes) + " bytes",
                "invalid_request_error");
      Send(a, /*keep_alive=*/false, 11);
      return;
    }
    if (ec) return Close();
    auto req = parser_->release();
    server_.requests++;
    HttpAnswer a = HandleInstructorRequest(*server_.instructor, server_.options, std::string(req.method_string()),
                                           std::string(req.target()), req.body());
    Send(a, req.keep_alive(), req.version());
  }

  void Send(const HttpAnswer& a, bool keep_alive, unsigned version) {
    res_ = {};
    res_.version(version);
    res_.result(a.status);
    res_.set(http::field::server, "demian-instructor-server");
    res_.set(http::field::content_type, "application/json");
    res_.keep_alive(keep_alive);
    res_.body() = a.body;
    res_.prepare_payload();
    stream_.expires_after(std::chrono::seconds(60));
    http::async_write(stream_, res_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec || !self->res_.keep_alive()) return self->Close();
      self->Read();
    });
  }

  void Close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
    stream_.socket().close(ec);
  }

  beast::tcp_stream stream_;
  InstructorServer::Impl& server_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  http::response<http::string_body> res_;
};

void Accept(InstructorServer::Impl& s) {
  s.acceptor->async_accept([&s](beast::error_code ec, tcp::socket socket) {
    if (ec) {
      if (!s.stopped) Accept(s);
      return;
    }
    socket.set_option(tcp::no_delay(true), ec);
    std::make_shared<Session>(std::move(socket), s)->Start();
    Accept(s);
  });
}

}  // namespace

InstructorServer::InstructorServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
InstructorServer::~InstructorServer() { Stop(); }
uint16_t InstructorServer::port() const { return impl_->port; }
int64_t InstructorServer::requests() const { return impl_->requests; }

Result<std::unique_ptr<InstructorServer>> InstructorServer::Start(LearnedInstructor& instructor,
                                                                  const InstructorServerOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->instructor = &instructor;
  impl->options = options;
  beast::error_code ec;
  auto address = asio::ip::make_address(options.host, ec);
  if (ec) return Status::InvalidArgument("listen host '" + options.host + "' is not an IP address");
  tcp::endpoint endpoint(address, options.port);
  impl->acceptor.emplace(impl->io);
  impl->acceptor->open(endpoint.protocol(), ec);
  if (!ec) impl->acceptor->set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor->bind(endpoint, ec);
  if (!ec) impl->acceptor->listen(asio::socket_base::max_listen_connections, ec);
  if (ec)
    return Status::Io("cannot listen on " + options.host + ":" + std::to_string(options.port) + ": " + ec.message());
  impl->port = impl->acceptor->local_endpoint().port();
  Accept(*impl);
  Impl* raw = impl.get();
  impl->thread = std::thread([raw] { raw->io.run(); });
  return std::unique_ptr<InstructorServer>(new InstructorServer(std::move(impl)));
}

void InstructorServer::Stop() {
  if (!impl_ || impl_->stopped.exchange(true)) return;
  asio::post(impl_->io, [this] {
    beast::error_code ec;
    impl_->acceptor->close(ec);
  });
  impl_->io.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

}  // namespace demian::learned_instructor
