// fake_vlm_server — a local OpenAI-compatible chat-completions server for tests and benchmarks.
//
// It answers POST /v1/chat/completions (and /chat/completions) at once with a valid reply for
// the fields the request's response_format json_schema asks for: {"<field>": "<field>: ..."},
// so a test can tell which aspect was answered. It CHECKS what it is sent and counts every
// violation (and answers it with HTTP 400 naming it):
//   * the body is JSON with the expected model (--model, when given);
//   * messages hold a user message whose content is an array of parts; every image part is a
//     data:image/jpeg;base64 URL whose bytes decode and start with the JPEG SOI (FFD8) and end
//     with EOI (FFD9);
//   * the last part of the first user message is a text part naming every schema field (the
//     aspect instruction comes last), and no image follows it;
//   * response_format is {"type":"json_schema","json_schema":{"strict":true,"schema":{
//     "properties":{...}}}};
//   * with --require-key-env VAR: "Authorization: Bearer $VAR" (otherwise HTTP 401).
// GET /stats returns counters as JSON: requests, ok, max_in_flight, in_flight, violations,
// violation_messages (last 50), faults, corrections (requests carrying an assistant turn),
// no_thinking (requests with chat_template_kwargs.enable_thinking=false), with_auth, aspects,
// instructor (requests answered in instructor mode: --instructor-answer, no response_format),
// and with --report-cached prompt_tokens / cached_tokens summed over the requests answered (their
// ratio is the prefix-cacheable share of a run).
//
// Faults, selected for every request with --fault SPEC, or per request by a marker
// "[[fault:SPEC]]" anywhere in the first user message's text (e.g. in the context block), or
// by the header "X-Fake-Fault: SPEC". SPEC is KIND[=ARG][*N]; with *N only the first N requests
// of the same identity (the first user message's text + schema name, so a retry or corrective
// round of one request shares it) misbehave, later ones are answered normally. Kinds:
//   500 | 502 | 503 | 400 | 401 | 404   that HTTP status with an OpenAI-style error body
//   429[=S]        429 with "Retry-After: S" (default --retry-after)
//   429date[=S]    429 with Retry-After as an HTTP date S seconds ahead
//   slow[=MS]      answer after MS milliseconds (default 1000)
//   drop           send half a response, then close the connection
//   nonjson        200 with an HTML body
//   nofield        content is JSON without the requested fields
//   notstring      the fields are numbers
//   sentences3     every field has three sentences
//   empty          content "" with finish_reason "length" (a thinking model out of tokens)
//   fence          the JSON content wrapped in a ```json fence (valid after stripping)
//   parts          content as an array of text parts (valid)
//   big            a 5 MiB body
//   echoauth       401 whose body quotes the Authorization header back
// --delay-ms adds latency to every reply; --report-cached adds
// usage.prompt_tokens_details.cached_tokens the way a prefix-caching server (vLLM, SGLang) counts
// them: the tokens of the longest prefix of [system message, user parts except the last] that an
// earlier request started with (at part granularity; the last part, the instruction, is never
// cached). Tokens are estimated per part: 66 per image, characters / 4 per text (the system
// message included), and prompt_tokens is their sum.
//
// --port 0 picks a free port; the port is printed on stdout as the first line. Binds 127.0.0.1
// unless --host says otherwise.
#include <utility>  // Boost 1.74's asio/awaitable.hpp uses std::exchange without including it

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <deque>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_set>
#include <vector>

#include "common/base64.h"

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using nlohmann::json;

namespace {

struct Config {
  std::string host = "127.0.0.1";
  int port = 0;
  int threads = 1;
  std::string model;
  std::string fault;
  int delay_ms = 0;
  int retry_after_s = 1;
  bool report_cached = false;
  std::string require_key_env;
  std::optional<std::string> instructor_answer;  // answer for requests without response_format
  size_t max_body = 64u << 20;
};

struct FaultSpec {
  std::string kind;
  std::string arg;
  int times = -1;  // -1 = always
};

std::optional<FaultSpec> ParseFault(std::string spec) {
  if (spec.empty()) return std::nullopt;
  FaultSpec f;
  if (auto star = spec.find('*'); star != std::string::npos) {
    f.times = std::atoi(spec.c_str() + star + 1);
    spec = spec.substr(0, star);
  }
  if (auto eq = spec.find('='); eq != std::string::npos) {
    f.arg = spec.substr(eq + 1);
    spec = spec.substr(0, eq);
  }
  f.kind = spec;
  return f;
}

struct Stats {
  std::mutex mu;
  int64_t requests = 0, chat_requests = 0, ok = 0, violations = 0, faults = 0, corrections = 0;
  int64_t no_thinking = 0, with_auth = 0, instructor = 0;
  int64_t prompt_tokens = 0, cached_tokens = 0;  // summed over answered requests with --report-cached
  int in_flight = 0, max_in_flight = 0;
  std::deque<std::string> violation_messages;
  std::map<std::string, int64_t> aspects;
  std::map<size_t, int> identity_counts;  // fault *N bookkeeping
  std::unordered_set<size_t> prefixes;     // for cached_tokens: chained hashes of part prefixes

  void Violation(const std::string& m) {
    violations++;
    violation_messages.push_back(m);
    if (violation_messages.size() > 50) violation_messages.pop_front();
  }
  json ToJson() {
    std::lock_guard<std::mutex> lock(mu);
    return {{"requests", requests}, {"chat_requests", chat_requests}, {"ok", ok},
            {"max_in_flight", max_in_flight}, {"in_flight", in_flight}, {"violations", violations},
            {"violation_messages", violation_messages}, {"faults", faults},
            {"corrections", corrections}, {"no_thinking", no_thinking}, {"with_auth", with_auth},
            {"aspects", aspects}, {"instructor", instructor},
            {"prompt_tokens", prompt_tokens}, {"cached_tokens", cached_tokens}};
  }
};

// What to send back for one request.
struct Plan {
  using Headers = std::vector<std::pair<std::string, std::string>>;
  Plan() = default;
  Plan(int s, std::string b, Headers h = {}, int d = 0)
      : status(s), body(std::move(b)), headers(std::move(h)), delay_ms(d) {}
  int status = 200;
  std::string body;
  Headers headers;
  int delay_ms = 0;
  bool drop = false;
};

std::string ErrorBody(const std::string& message, const std::string& type) {
  return json{{"error", {{"message", message}, {"type", type}}}}.dump();
}

std::string HttpDate(std::time_t t) {
  char buf[64];
  std::tm tm;
  gmtime_r(&t, &tm);
  std::strftime(buf, sizeof buf, "%a, %d %b %Y %H:%M:%S GMT", &tm);
  return buf;
}

class Server {
 public:
  explicit Server(Config cfg) : cfg_(std::move(cfg)), global_fault_(ParseFault(cfg_.fault)) {
    if (!cfg_.require_key_env.empty()) {
      const char* k = std::getenv(cfg_.require_key_env.c_str());
      expected_auth_ = "Bearer " + std::string(k ? k : "");
    }
  }

  Stats& stats() { return stats_; }

  Plan Handle(const http::request<http::string_body>& req) {
    std::string target(req.target());
    {
      std::lock_guard<std::mutex> lock(stats_.mu);
      stats_.requests++;
    }
    if (req.method() == http::verb::get && target == "/stats") return {200, stats_.ToJson().dump()};
    if (req.method() == http::verb::get && (target == "/health" || target == "/v1/models")) {
      return {200, json{{"object", "list"}, {"data", json::array({{{"id", cfg_.model}}})}}.dump()};
    }
    if (req.method() != http::verb::post || (target != "/v1/chat/completions" && target != "/chat/completions")) {
      return {404, ErrorBody("no route " + std::string(req.method_string()) + " " + target, "not_found")};
    }
    std::lock_guard<std::mutex> lock(stats_.mu);
    stats_.chat_requests++;
    auto auth = req.find(http::field::authorization);
    if (auth != req.end()) stats_.with_auth++;
    if (!expected_auth_.empty() && (auth == req.end() || auth->value() != expected_auth_)) {
      return {401, ErrorBody("invalid API key", "authentication_error")};
    }
    return Chat(req, auth != req.end() ? std::string(auth->value()) : "");
  }

 private:
  Plan Violation(const std::string& m) {
    stats_.Violation(m);
    return {400, ErrorBody("fake_vlm_server: " + m, "invalid_request_error")};
  }

  // Caller holds stats_.mu.
  Plan Chat(const http::request<http::string_body>& req, const std::string& auth) {
    json j = json::parse(req.body(), nullptr, false);
    if (j.is_discarded() || !j.is_object()) return Violation("body is not a JSON object");
    std::string model = j.value("model", "");
    if (!cfg_.model.empty() && model != cfg_.model) return Violation("model '" + model + "' != '" + cfg_.model + "'");
    if (j.contains("chat_template_kwargs") && j["chat_template_kwargs"].is_object() &&
        j["chat_template_kwargs"].value("enable_thinking", true) == false) {
      stats_.no_thinking++;
    }
    // response_format
    const json* rf = j.contains("response_format") ? &j["response_format"] : nullptr;
    std::vector<std::string> fields;
    std::string schema_name;
    // Instructor mode: a request without response_format is a fine-tuned instructor's free-text
    // question (frames + task); it gets --instructor-answer as plain text.
    const bool instructor = !rf && cfg_.instructor_answer.has_value();
    if (!instructor) {
      if (!rf || !rf->is_object() || rf->value("type", "") != "json_schema" || !rf->contains("json_schema") ||
          !(*rf)["json_schema"].is_object()) {
        return Violation("response_format json_schema missing");
      }
      const json& js = (*rf)["json_schema"];
      if (!js.contains("strict") || js["strict"] != true) return Violation("json_schema.strict is not true");
      if (!js.contains("schema") || !js["schema"].is_object() || !js["schema"].contains("properties") ||
          !js["schema"]["properties"].is_object() || js["schema"]["properties"].empty()) {
        return Violation("json_schema.schema.properties missing");
      }
      for (auto& [k, v] : js["schema"]["properties"].items()) fields.push_back(k);
      schema_name = js.value("name", "");
    }
    // messages
    if (!j.contains("messages") || !j["messages"].is_array()) return Violation("messages missing");
    const json& messages = j["messages"];
    const json* user = nullptr;
    for (const auto& m : messages) {
      if (!m.is_object()) return Violation("a message is not an object");
      std::string role = m.value("role", "");
      if (role == "assistant") stats_.corrections++;
      if (role == "user" && !user) user = &m;
    }
    if (!user) return Violation("no user message");
    if (!user->contains("content") || !(*user)["content"].is_array() || (*user)["content"].empty()) {
      return Violation("user content is not an array of parts");
    }
    const json& parts = (*user)["content"];
    std::string text;  // all text of the first user message
    std::string last_text;  // the last part's text (the instructor's task)
    int images = 0;
    // Prefix-cache bookkeeping: (chained hash, tokens so far) after each cacheable part.
    std::vector<std::pair<size_t, int64_t>> prefix_points;
    size_t chain = 0;
    int64_t prefix_tokens = 0;
    auto extend = [&](char kind, std::string_view bytes, int64_t tokens) {
      size_t h = std::hash<std::string_view>{}(bytes);
      chain = chain * 1000003u ^ (h + static_cast<size_t>(kind) + 0x9e3779b97f4a7c15ull + (chain << 6) + (chain >> 2));
      prefix_tokens += tokens;
      prefix_points.emplace_back(chain, prefix_tokens);
    };
    int64_t system_tokens = 0;
    if (messages.size() > 0 && messages[0].is_object() && messages[0].value("role", "") == "system" &&
        messages[0].contains("content") && messages[0]["content"].is_string()) {
      const std::string& sys = messages[0]["content"].get_ref<const std::string&>();
      system_tokens = static_cast<int64_t>(sys.size() / 4);
      extend('s', sys, system_tokens);
    }
    int64_t text_tokens = 0;
    for (size_t i = 0; i < parts.size(); ++i) {
      const json& p = parts[i];
      std::string type = p.is_object() ? p.value("type", "") : "";
      bool last = i + 1 == parts.size();
      if (type == "text") {
        if (!p.contains("text") || !p["text"].is_string()) return Violation("text part without text");
        const std::string& t = p["text"].get_ref<const std::string&>();
        text += t;
        text += '\n';
        text_tokens += static_cast<int64_t>(t.size() / 4);
        if (!last) extend('t', t, static_cast<int64_t>(t.size() / 4));
        if (last) last_text = t;
        if (last) {
          for (const auto& f : fields) {
            if (t.find(f) == std::string::npos) return Violation("last part does not name field '" + f + "'");
          }
        }
      } else if (type == "image_url") {
        if (last) return Violation("an image is the last part (the instruction must be last)");
        std::string url;
        if (p.contains("image_url") && p["image_url"].is_object() && p["image_url"].contains("url") &&
            p["image_url"]["url"].is_string()) {
          url = p["image_url"]["url"].get<std::string>();
        }
        static const std::string kPrefix = "data:image/jpeg;base64,";
        if (url.rfind(kPrefix, 0) != 0) return Violation("image " + std::to_string(images) + " is not a JPEG data URL");
        auto bytes = demian::Base64Decode(std::string_view(url).substr(kPrefix.size()), demian::Base64Padding::kStrict);
        if (!bytes.ok()) return Violation("image " + std::to_string(images) + " is not valid base64");
        if (bytes->size() < 4 || static_cast<unsigned char>((*bytes)[0]) != 0xFF ||
            static_cast<unsigned char>((*bytes)[1]) != 0xD8 ||
            static_cast<unsigned char>((*bytes)[bytes->size() - 2]) != 0xFF ||
            static_cast<unsigned char>((*bytes)[bytes->size() - 1]) != 0xD9) {
          return Violation("image " + std::to_string(images) + " lacks JPEG SOI/EOI markers");
        }
        extend('i', url, 66);
        images++;
      } else {
        return Violation("part " + std::to_string(i) + " has type '" + type + "'");
      }
    }

    // Which fault applies: header, then marker, then the server-wide one.
    std::optional<FaultSpec> fault;
    if (auto h = req.find("X-Fake-Fault"); h != req.end()) fault = ParseFault(std::string(h->value()));
    if (!fault) {
      if (auto p = text.find("[[fault:"); p != std::string::npos) {
        auto e = text.find("]]", p);
        if (e != std::string::npos) fault = ParseFault(text.substr(p + 8, e - p - 8));
      }
    }
    if (!fault) fault = global_fault_;
    if (fault && fault->times >= 0) {
      size_t identity = std::hash<std::string>{}(text + "\x1f" + schema_name);
      int& seen = stats_.identity_counts[identity];
      if (seen++ >= fault->times) fault.reset();
    }
    if (fault) stats_.faults++;
    std::string kind = fault ? fault->kind : "";
    auto arg_or = [&](int d) { return fault && !fault->arg.empty() ? std::atoi(fault->arg.c_str()) : d; };

    Plan plan;
    plan.delay_ms = cfg_.delay_ms;
    if (kind == "500" || kind == "502" || kind == "503" || kind == "400" || kind == "401" || kind == "404") {
      return {std::atoi(kind.c_str()), ErrorBody("injected fault " + kind, "fake_fault"), {}, plan.delay_ms};
    }
    if (kind == "429") {
      return {429, ErrorBody("rate limited", "rate_limit"), {{"Retry-After", std::to_string(arg_or(cfg_.retry_after_s))}}, 0};
    }
    if (kind == "429date") {
      return {429, ErrorBody("rate limited", "rate_limit"), {{"Retry-After", HttpDate(std::time(nullptr) + arg_or(2))}}, 0};
    }
    if (kind == "echoauth") return {401, "{\"error\":{\"message\":\"bad key: " + auth + "\"}}", {}, 0};
    if (kind == "nonjson") return {200, "<html><body>502 Bad Gateway</body></html>", {{"Content-Type", "text/html"}}, 0};
    if (kind == "drop") {
      plan.drop = true;
      return plan;
    }
    if (kind == "big") return {200, std::string(5u << 20, ' ') + "{}", {}, 0};
    if (kind == "slow") plan.delay_ms += arg_or(1000);

    json content = json::object();
    for (const auto& f : fields) {
      if (kind == "nofield") {
        content["something_else"] = "an answer without the field";
      } else if (kind == "notstring") {
        content[f] = 42;
      } else if (kind == "sentences3") {
        content[f] = f + ": the arm reaches forward. The gripper closes. The cube is lifted.";
      } else {
        content[f] = f + ": the gripper moves 0.1 m forward, e.g. towards the cube.";
      }
      stats_.aspects[f]++;
    }
    std::string content_text = content.dump();
    if (instructor) {
      // "{task}" in the answer is replaced by the request's last text part (the task).
      content_text = *cfg_.instructor_answer;
      std::string task = last_text;
      while (!task.empty() && task.back() == '\n') task.pop_back();
      if (auto at = content_text.find("{task}"); at != std::string::npos) content_text.replace(at, 6, task);
      if (kind == "sentences3") content_text = "Reach for it. Grasp it. Lift it.";
      stats_.instructor++;
    }
    std::string finish = "stop";
    if (kind == "empty") {
      content_text = "";
      finish = "length";
    } else if (kind == "fence") {
      content_text = "```json\n" + content_text + "\n```";
    }
    int64_t prompt_tokens = system_tokens + 66 * images + text_tokens;
    json usage = {{"prompt_tokens", prompt_tokens},
                  {"completion_tokens", static_cast<int64_t>(content_text.size() / 4 + 1)}};
    usage["total_tokens"] = usage["prompt_tokens"].get<int64_t>() + usage["completion_tokens"].get<int64_t>();
    if (cfg_.report_cached) {
      int64_t cached = 0;
      for (const auto& [key, tokens] : prefix_points) {
        if (!stats_.prefixes.count(key)) break;
        cached = tokens;
      }
      if (stats_.prefixes.size() > 1000000) stats_.prefixes.clear();
      for (const auto& point : prefix_points) stats_.prefixes.insert(point.first);
      usage["prompt_tokens_details"] = {{"cached_tokens", cached}};
      stats_.prompt_tokens += prompt_tokens;
      stats_.cached_tokens += cached;
    }
    json message = {{"role", "assistant"}};
    if (kind == "parts") {
      message["content"] = json::array({{{"type", "text"}, {"text", content_text.substr(0, 5)}},
                                        {{"type", "text"}, {"text", content_text.substr(5)}}});
    } else {
      message["content"] = content_text;
    }
    json reply = {{"id", "chatcmpl-fake-" + std::to_string(stats_.chat_requests)},
                  {"object", "chat.completion"},
                  {"created", static_cast<int64_t>(std::time(nullptr))},
                  {"model", model},
                  {"choices", json::array({{{"index", 0}, {"message", message}, {"finish_reason", finish}}})},
                  {"usage", usage}};
    if (!kind.empty() && kind != "slow" && kind != "fence" && kind != "parts") {
      // a fault reply; not counted as ok
    } else {
      stats_.ok++;
    }
    plan.body = reply.dump();
    return plan;
  }

  Config cfg_;
  std::optional<FaultSpec> global_fault_;
  std::string expected_auth_;
  Stats stats_;
};

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, Server& server, size_t max_body)
      : socket_(std::move(socket)), timer_(socket_.get_executor()), server_(server), max_body_(max_body) {}

  void Start() { Read(); }

 private:
  void Read() {
    parser_.emplace();
    parser_->body_limit(max_body_);
    http::async_read(socket_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, size_t) {
      self->OnRead(ec);
    });
  }

  void OnRead(beast::error_code ec) {
    if (ec) {
      if (ec == http::error::body_limit) {
        // Too large: say so and close.
        res_ = {};
        res_.result(413);
        res_.body() = ErrorBody("request body too large", "invalid_request_error");
        res_.prepare_payload();
        http::async_write(socket_, res_, [self = shared_from_this()](beast::error_code, size_t) { self->Close(); });
      }
      return;
    }
    req_ = parser_->release();
    {
      std::lock_guard<std::mutex> lock(server_.stats().mu);
      Stats& s = server_.stats();
      s.in_flight++;
      s.max_in_flight = std::max(s.max_in_flight, s.in_flight);
    }
    plan_ = server_.Handle(req_);
    if (plan_.delay_ms > 0) {
      timer_.expires_after(std::chrono::milliseconds(plan_.delay_ms));
      timer_.async_wait([self = shared_from_this()](beast::error_code) { self->Send(); });
    } else {
      Send();
    }
  }

  void Done() {
    std::lock_guard<std::mutex> lock(server_.stats().mu);
    server_.stats().in_flight--;
  }

  void Send() {
    if (plan_.drop) {
      raw_ = "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 4000\r\n\r\n{\"choices\": [";
      asio::async_write(socket_, asio::buffer(raw_), [self = shared_from_this()](beast::error_code, size_t) {
        self->Done();
        self->Close();
      });
      return;
    }
    res_ = {};
    res_.version(req_.version());
    res_.result(plan_.status);
    res_.set(http::field::server, "fake_vlm_server");
    res_.set(http::field::content_type, "application/json");
    for (auto& [k, v] : plan_.headers) res_.set(k, v);
    res_.keep_alive(req_.keep_alive());
    res_.body() = std::move(plan_.body);
    res_.prepare_payload();
    http::async_write(socket_, res_, [self = shared_from_this()](beast::error_code ec, size_t) {
      self->Done();
      if (ec || !self->res_.keep_alive()) {
        self->Close();
        return;
      }
      self->Read();
    });
  }

  void Close() {
    beast::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

  tcp::socket socket_;
  asio::steady_timer timer_;
  Server& server_;
  size_t max_body_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  http::request<http::string_body> req_;
  http::response<http::string_body> res_;
  Plan plan_;
  std::string raw_;
};

void Accept(tcp::acceptor& acceptor, Server& server, size_t max_body) {
  acceptor.async_accept([&acceptor, &server, max_body](beast::error_code ec, tcp::socket socket) {
    if (!ec) {
      socket.set_option(tcp::no_delay(true), ec);
      std::make_shared<Session>(std::move(socket), server, max_body)->Start();
    }
    Accept(acceptor, server, max_body);
  });
}

}  // namespace

int main(int argc, char** argv) {
  Config cfg;
  CLI::App app{"fake OpenAI-compatible VLM server for DeMiAn tests"};
  app.add_option("--host", cfg.host, "address to bind (default 127.0.0.1)");
  app.add_option("--port", cfg.port, "port; 0 picks a free one (printed on stdout)");
  app.add_option("--threads", cfg.threads, "I/O threads")->check(CLI::Range(1, 64));
  app.add_option("--model", cfg.model, "expected model name (a mismatch is a violation)");
  app.add_option("--fault", cfg.fault, "fault for every request: KIND[=ARG][*N]");
  app.add_option("--delay-ms", cfg.delay_ms, "latency added to every reply");
  app.add_option("--retry-after", cfg.retry_after_s, "Retry-After seconds for the 429 fault");
  app.add_flag("--report-cached", cfg.report_cached, "report usage.prompt_tokens_details.cached_tokens");
  app.add_option("--require-key-env", cfg.require_key_env, "require 'Authorization: Bearer $VAR'");
  app.add_option("--instructor-answer", cfg.instructor_answer,
                 "answer requests without response_format (a served instructor) with this text; "
                 "{task} = the request's task; \"\" = abstain");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    asio::io_context io(cfg.threads);
    Server server(cfg);
    tcp::acceptor acceptor(io, tcp::endpoint(asio::ip::make_address(cfg.host), static_cast<unsigned short>(cfg.port)));
    std::cout << acceptor.local_endpoint().port() << std::endl;
    Accept(acceptor, server, cfg.max_body);
    std::vector<std::thread> threads;
    for (int i = 1; i < cfg.threads; ++i) threads.emplace_back([&io] { io.run(); });
    io.run();
    for (auto& t : threads) t.join();
  } catch (const std::exception& e) {
    std::cerr << "fake_vlm_server: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
