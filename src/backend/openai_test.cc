// openai_test.cc — the openai backend against tools/fake_vlm_server: the fault suite
// (every misbehaviour ends with the right status and attempt count), concurrency, endpoint
// failover, and that the API key never leaks.
#include "backend/openai.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <netinet/in.h>
#include <turbojpeg.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <mutex>
#include <sstream>

#include <nlohmann/json.hpp>

#include "backend/openai_request.h"
#include "testing/testing.h"

namespace demian::backend {
namespace {
namespace openai_test {

using nlohmann::json;

// The fake server as a child process (testing::Background: killed and reaped when the object dies).
class FakeServer {
 public:
  explicit FakeServer(std::vector<std::string> args = {}) {
    std::vector<std::string> argv = {demian::testing::ToolBin("fake_vlm_server"), "--port", "0"};
    argv.insert(argv.end(), args.begin(), args.end());
    server_ = std::make_unique<demian::testing::Background>(argv);
    port_ = demian::testing::StartServerPort(*server_);
  }
  bool ok() const { return port_ > 0; }
  std::string base() const { return "http://127.0.0.1:" + std::to_string(port_) + "/v1"; }
  json Stats() const { return json::parse(demian::testing::HttpGet(port_, "/stats"), nullptr, false); }

 private:
  std::unique_ptr<demian::testing::Background> server_;
  int port_ = 0;
};

std::string TinyJpeg(int shade) {
  const int w = 16, h = 16;
  std::vector<unsigned char> rgb(w * h * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<unsigned char>((i * 7 + shade) & 0xFF);
  tjhandle tj = tjInitCompress();
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  tjCompress2(tj, rgb.data(), w, 0, h, TJPF_RGB, &buf, &size, TJSAMP_420, 80, 0);
  std::string out(reinterpret_cast<char*>(buf), size);
  tjFree(buf);
  tjDestroy(tj);
  return out;
}

struct Fixture {
  segment::Segment segment;
  std::shared_ptr<const std::vector<std::string>> frames =
      std::make_shared<std::vector<std::string>>(std::vector<std::string>{TinyJpeg(1), TinyJpeg(90)});

  AnnotationRequest Request(const std::vector<std::string>& aspects, const std::string& context) const {
    AnnotationRequest r;
    r.segment = &segment;
    r.aspects = aspects;
    r.system_text = "You annotate robot demonstrations.";
    r.frames_jpeg = frames;
    r.context_text = context;
    for (const auto& a : AllAspects()) r.instructions[a] = "Describe the " + a + ".";
    r.max_sentences = 2;
    return r;
  }
};

OpenAiOptions Options(const FakeServer& s) {
  OpenAiOptions o;
  o.endpoints = {s.base()};
  o.model = "fake-vl";
  o.concurrency = 4;
  o.backoff_base_s = 0.01;
  o.backoff_max_s = 0.05;
  o.timeout_s = 10;
  o.max_attempts = 4;
  o.api_key_env = "DEMIAN_TEST_UNSET_KEY";
  return o;
}

std::unique_ptr<Backend> Make(const OpenAiOptions& o) {
  auto b = MakeOpenAiBackend(o);
  EXPECT_TRUE(b.ok()) << b.status().ToString();
  return b.ok() ? std::move(b).value() : nullptr;
}

// Submits every request and returns the replies in submission order.
std::vector<AnnotationReply> RunAll(Backend& b, std::vector<AnnotationRequest> requests) {
  std::mutex mu;
  std::vector<AnnotationReply> replies(requests.size());
  std::vector<int> calls(requests.size(), 0);
  for (size_t i = 0; i < requests.size(); ++i) {
    b.Submit(std::move(requests[i]), [&, i](AnnotationReply r) {
      std::lock_guard<std::mutex> lock(mu);
      replies[i] = std::move(r);
      calls[i]++;
    });
  }
  b.Drain();
  for (int c : calls) EXPECT_EQ(c, 1) << "done must run exactly once";
  return replies;
}

AnnotationReply RunOne(Backend& b, AnnotationRequest r) { return RunAll(b, {std::move(r)})[0]; }

const AspectResult& Only(const AnnotationReply& r) { return r.results.begin()->second; }

#define START_SERVER(var, ...)        \
  FakeServer var{__VA_ARGS__};        \
  ASSERT_TRUE(var.ok()) << "fake_vlm_server did not start"

TEST(OpenAi, AnswersEveryAspectAndChecksOut) {
  START_SERVER(server, {"--model", "fake-vl"});
  Fixture f;
  auto b = Make(Options(server));
  std::vector<AnnotationRequest> reqs;
  for (const auto& a : AllAspects()) reqs.push_back(f.Request({a}, "Task: pick up the cube."));
  auto replies = RunAll(*b, std::move(reqs));
  for (size_t i = 0; i < replies.size(); ++i) {
    const std::string& aspect = AllAspects()[i];
    ASSERT_EQ(replies[i].results.count(aspect), 1u);
    const AspectResult& r = replies[i].results.at(aspect);
    EXPECT_EQ(r.status, AnnotationStatus::kOk) << r.error;
    EXPECT_EQ(r.text.rfind(aspect + ":", 0), 0u) << r.text;  // the server answered this aspect
    EXPECT_EQ(replies[i].attempts, 1);
    EXPECT_GT(replies[i].tokens_in, 2 * 66);
    EXPECT_GT(replies[i].tokens_out, 0);
    EXPECT_FALSE(replies[i].tokens_cached.has_value()) << "server did not report cached tokens";
    EXPECT_EQ(replies[i].model, "fake-vl");
    EXPECT_GT(replies[i].latency_ms, 0);
  }
  json st = server.Stats();
  EXPECT_EQ(st["violations"], 0) << st.dump();
  EXPECT_EQ(st["ok"], 4);
  EXPECT_EQ(st["aspects"]["reasoning"], 1);
}

TEST(OpenAi, CachedTokensWhenReportedAndNoThinkingFlag) {
  START_SERVER(server, {"--report-cached"});
  Fixture f;
  OpenAiOptions o = Options(server);
  o.concurrency = 1;
  o.no_thinking = true;
  auto b = Make(o);
  std::vector<AnnotationRequest> reqs;
  for (const auto& a : AllAspects()) reqs.push_back(f.Request({a}, "Task: stack."));
  std::vector<int64_t> instruction_tokens;
  for (const auto& r : reqs) instruction_tokens.push_back(static_cast<int64_t>(InstructionText(r, r.aspects).size() / 4));
  auto replies = RunAll(*b, std::move(reqs));
  ASSERT_TRUE(replies[0].tokens_cached.has_value());
  EXPECT_EQ(*replies[0].tokens_cached, 0);  // first sight of the prefix
  for (size_t i = 1; i < replies.size(); ++i) {
    ASSERT_TRUE(replies[i].tokens_cached.has_value());
    EXPECT_GT(*replies[i].tokens_cached, 2 * 66) << "the system text, the frames and the context are shared";
    // Everything but the aspect instruction (the last part) is a prefix the server has seen.
    EXPECT_EQ(replies[i].tokens_in - *replies[i].tokens_cached, instruction_tokens[i]) << "call " << i;
  }
  json st = server.Stats();
  EXPECT_EQ(st["no_thinking"], 4);
  EXPECT_EQ(st["violations"], 0) << st.dump();
}

TEST(OpenAi, JointModeOneCallFourFields) {
  START_SERVER(server);
  Fixture f;
  auto b = Make(Options(server));
  auto r = RunOne(*b, f.Request(AllAspects(), "Task: open the drawer."));
  ASSERT_EQ(r.results.size(), 4u);
  for (const auto& a : AllAspects()) {
    EXPECT_EQ(r.results[a].status, AnnotationStatus::kOk) << r.results[a].error;
    EXPECT_EQ(r.results[a].text.rfind(a + ":", 0), 0u);
  }
  EXPECT_EQ(server.Stats()["chat_requests"], 1);
}

TEST(OpenAi, ServerErrorsAreRetriedThenSucceed) {
  START_SERVER(server);
  Fixture f;
  auto b = Make(Options(server));
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:500*2]] a"), f.Request({"arm_pose"}, "[[fault:503*1]] b")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk) << Only(replies[0]).error;
  EXPECT_EQ(replies[0].attempts, 3);
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kOk);
  EXPECT_EQ(replies[1].attempts, 2);
}

TEST(OpenAi, PersistentServerErrorFailsAfterMaxAttempts) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  o.max_attempts = 3;
  auto b = Make(o);
  auto r = RunOne(*b, f.Request({"arm_pose"}, "[[fault:500]]"));
  EXPECT_EQ(Only(r).status, AnnotationStatus::kFailed);
  EXPECT_EQ(r.attempts, 3);
  EXPECT_NE(Only(r).error.find("gave up after 3 attempts"), std::string::npos) << Only(r).error;
  EXPECT_NE(Only(r).error.find("HTTP 500"), std::string::npos) << Only(r).error;
  EXPECT_EQ(server.Stats()["chat_requests"], 3);
}

TEST(OpenAi, ClientErrorsAreNotRetried) {
  START_SERVER(server);
  Fixture f;
  auto b = Make(Options(server));
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:400]]"), f.Request({"arm_pose"}, "[[fault:401]] x"),
                             f.Request({"arm_pose"}, "[[fault:404]] y")});
  for (const auto& r : replies) {
    EXPECT_EQ(Only(r).status, AnnotationStatus::kFailed);
    EXPECT_EQ(r.attempts, 1);
  }
  EXPECT_NE(Only(replies[0]).error.find("HTTP 400 from http://127.0.0.1:"), std::string::npos) << Only(replies[0]).error;
  EXPECT_NE(Only(replies[1]).error.find("HTTP 401"), std::string::npos);
  EXPECT_NE(Only(replies[1]).error.find("injected fault 401"), std::string::npos) << "a body excerpt is kept";
  EXPECT_EQ(server.Stats()["chat_requests"], 3);
}

TEST(OpenAi, RetryAfterIsHonoured) {
  START_SERVER(server, {"--retry-after", "1"});
  Fixture f;
  auto b = Make(Options(server));  // backoff would wait <= 50 ms
  auto t0 = std::chrono::steady_clock::now();
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:429*1]]"), f.Request({"arm_pose"}, "[[fault:429date=2*1]]")});
  double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (const auto& r : replies) {
    EXPECT_EQ(Only(r).status, AnnotationStatus::kOk) << Only(r).error;
    EXPECT_EQ(r.attempts, 2);
    EXPECT_GE(r.latency_ms, 900) << "Retry-After (seconds and HTTP date) must be waited for";
  }
  EXPECT_GE(elapsed, 0.9);
  EXPECT_LT(elapsed, 8);
}

TEST(OpenAi, TimeoutsAndDroppedConnectionsAreRetried) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  o.timeout_s = 0.5;
  auto b = Make(o);
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:slow=3000*1]]"), f.Request({"arm_pose"}, "[[fault:drop*2]]"),
                             f.Request({"arm_pose"}, "[[fault:slow=100]]")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk) << Only(replies[0]).error;
  EXPECT_EQ(replies[0].attempts, 2);
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kOk) << Only(replies[1]).error;
  EXPECT_EQ(replies[1].attempts, 3);
  EXPECT_EQ(Only(replies[2]).status, AnnotationStatus::kOk) << "slow but within the timeout";
  EXPECT_EQ(replies[2].attempts, 1);
}

TEST(OpenAi, PersistentDropAndTimeoutFailWithTheReason) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  o.timeout_s = 0.3;
  o.max_attempts = 2;
  auto b = Make(o);
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:drop]]"), f.Request({"arm_pose"}, "[[fault:slow=2000]]")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kFailed);
  EXPECT_NE(Only(replies[0]).error.find("transfer failed"), std::string::npos) << Only(replies[0]).error;
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kFailed);
  EXPECT_NE(Only(replies[1]).error.find("timed out"), std::string::npos) << Only(replies[1]).error;
  EXPECT_EQ(replies[1].attempts, 2);
}

TEST(OpenAi, NonJsonBodyIsRetried) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  o.max_attempts = 2;
  auto b = Make(o);
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:nonjson*1]]"), f.Request({"arm_pose"}, "[[fault:nonjson]]")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk);
  EXPECT_EQ(replies[0].attempts, 2);
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kFailed);
  EXPECT_NE(Only(replies[1]).error.find("not JSON"), std::string::npos) << Only(replies[1]).error;
}

TEST(OpenAi, InvalidContentGetsOneCorrectiveRetry) {
  START_SERVER(server);
  Fixture f;
  auto b = Make(Options(server));
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:sentences3*1]]"),
                             f.Request({"arm_pose"}, "[[fault:sentences3]]"),
                             f.Request({"physical_motion"}, "[[fault:nofield]]"),
                             f.Request({"reasoning"}, "[[fault:notstring*1]]")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk) << Only(replies[0]).error;
  EXPECT_EQ(replies[0].attempts, 2);
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kFailed);
  EXPECT_EQ(Only(replies[1]).text, "") << "invalid text is never returned";
  EXPECT_EQ(Only(replies[1]).error, "invalid after a corrective retry: 3 sentences > 2 in 'arm_pose'");
  EXPECT_EQ(replies[1].attempts, 2) << "exactly one corrective retry";
  EXPECT_EQ(Only(replies[2]).error, "invalid after a corrective retry: reply has no 'physical_motion' field");
  EXPECT_EQ(Only(replies[3]).status, AnnotationStatus::kOk);
  EXPECT_GT(replies[1].tokens_in, replies[0].tokens_in / 2) << "tokens of both calls are counted";
  json st = server.Stats();
  EXPECT_EQ(st["corrections"], 4) << "each corrective request carries the previous reply";
  EXPECT_EQ(st["violations"], 0) << st.dump();
}

TEST(OpenAi, JointModeFailsEveryInvalidFieldAfterOneCorrection) {
  START_SERVER(server);
  Fixture f;
  auto b = Make(Options(server));
  auto r = RunOne(*b, f.Request(AllAspects(), "[[fault:sentences3]]"));
  for (const auto& a : AllAspects()) EXPECT_EQ(r.results[a].status, AnnotationStatus::kFailed);
  EXPECT_EQ(r.attempts, 2);
}

TEST(OpenAi, EmptyContentIsRetried) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  o.max_attempts = 3;
  auto b = Make(o);
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:empty*1]]"), f.Request({"arm_pose"}, "[[fault:empty]]")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk);
  EXPECT_EQ(replies[0].attempts, 2);
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kFailed);
  EXPECT_EQ(replies[1].attempts, 3);
  EXPECT_NE(Only(replies[1]).error.find("finish_reason=length"), std::string::npos) << Only(replies[1]).error;
}

TEST(OpenAi, LenientShapesAndOversizedBodies) {
  START_SERVER(server);
  Fixture f;
  auto b = Make(Options(server));
  auto replies = RunAll(*b, {f.Request({"arm_pose"}, "[[fault:fence]]"), f.Request({"arm_pose"}, "[[fault:parts]]"),
                             f.Request({"arm_pose"}, "[[fault:big]]")});
  EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk) << Only(replies[0]).error;
  EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kOk) << Only(replies[1]).error;
  EXPECT_EQ(Only(replies[2]).status, AnnotationStatus::kFailed);
  EXPECT_NE(Only(replies[2]).error.find("larger than 4194304 bytes"), std::string::npos) << Only(replies[2]).error;
  EXPECT_EQ(replies[2].attempts, 1);
}

TEST(OpenAi, ConcurrencyReachesTheLimit) {
  START_SERVER(server, {"--delay-ms", "300"});
  Fixture f;
  OpenAiOptions o = Options(server);
  o.concurrency = 8;
  auto b = Make(o);
  std::vector<AnnotationRequest> reqs;
  for (int i = 0; i < 24; ++i) reqs.push_back(f.Request({"arm_pose"}, "segment " + std::to_string(i)));
  auto replies = RunAll(*b, std::move(reqs));
  for (const auto& r : replies) EXPECT_EQ(Only(r).status, AnnotationStatus::kOk);
  EXPECT_EQ(server.Stats()["max_in_flight"], 8);
  EXPECT_EQ(static_cast<OpenAiBackend&>(*b).Stats().max_in_flight, 8);
}

int DeadPort() {
  // A port that was just free: bind, read the port, close. Connections to it are refused.
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

TEST(OpenAi, FailingEndpointIsPutAsideAndWorkMovesToTheHealthyOne) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  std::string dead = "http://127.0.0.1:" + std::to_string(DeadPort()) + "/v1";
  o.endpoints = {dead, server.base()};
  o.concurrency = 2;
  o.endpoint_cooldown_s = 60;
  auto b = Make(o);
  std::vector<AnnotationRequest> reqs;
  for (int i = 0; i < 20; ++i) reqs.push_back(f.Request({"arm_pose"}, "segment " + std::to_string(i)));
  auto replies = RunAll(*b, std::move(reqs));
  for (const auto& r : replies) EXPECT_EQ(Only(r).status, AnnotationStatus::kOk) << Only(r).error;
  OpenAiStats st = static_cast<OpenAiBackend&>(*b).Stats();
  ASSERT_EQ(st.endpoints.size(), 2u);
  EXPECT_EQ(st.endpoints[0].put_aside, 1);
  EXPECT_LE(st.endpoints[0].requests, o.endpoint_failure_limit + o.concurrency) << "put aside, not retried";
  EXPECT_EQ(st.endpoints[1].requests, 20);
  EXPECT_EQ(server.Stats()["ok"], 20);
}

TEST(OpenAi, PutAsideEndpointIsTriedAgainAfterTheCooldown) {
  START_SERVER(server);
  Fixture f;
  OpenAiOptions o = Options(server);
  o.endpoints = {"http://127.0.0.1:" + std::to_string(DeadPort()) + "/v1", server.base()};
  o.concurrency = 1;
  o.endpoint_failure_limit = 1;
  o.endpoint_cooldown_s = 0.05;
  auto b = Make(o);
  for (int i = 0; i < 3; ++i) {
    auto r = RunOne(*b, f.Request({"arm_pose"}, "s" + std::to_string(i)));
    EXPECT_EQ(Only(r).status, AnnotationStatus::kOk);
    std::this_thread::sleep_for(std::chrono::milliseconds(80));
  }
  EXPECT_GE(static_cast<OpenAiBackend&>(*b).Stats().endpoints[0].put_aside, 2);
}

TEST(OpenAi, ApiKeyIsSentButNeverLeaks) {
  const std::string key = "sk-demian-test-9f8e7d6c5b4a";
  setenv("DEMIAN_TEST_KEY", key.c_str(), 1);
  std::ostringstream logs;
  auto previous = spdlog::default_logger();
  auto logger = std::make_shared<spdlog::logger>("capture", std::make_shared<spdlog::sinks::ostream_sink_mt>(logs));
  logger->set_level(spdlog::level::trace);
  spdlog::set_default_logger(logger);
  std::string produced;
  {
    START_SERVER(server, {"--require-key-env", "DEMIAN_TEST_KEY"});
    Fixture f;
    OpenAiOptions o = Options(server);
    o.api_key_env = "DEMIAN_TEST_KEY";
    o.max_attempts = 2;
    auto b = Make(o);
    auto replies = RunAll(*b, {f.Request({"arm_pose"}, "ok"), f.Request({"arm_pose"}, "[[fault:echoauth]]"),
                               f.Request({"arm_pose"}, "[[fault:500]]")});
    EXPECT_EQ(Only(replies[0]).status, AnnotationStatus::kOk) << Only(replies[0]).error;
    EXPECT_EQ(Only(replies[1]).status, AnnotationStatus::kFailed);
    EXPECT_NE(Only(replies[1]).error.find("[redacted]"), std::string::npos) << Only(replies[1]).error;
    for (const auto& r : replies) {
      for (const auto& [a, res] : r.results) produced += res.text + "\n" + res.error + "\n";
      produced += r.model + "\n";
    }
    json st = server.Stats();
    EXPECT_EQ(st["with_auth"], 4);
    produced += st.dump();
  }
  spdlog::set_default_logger(previous);
  produced += logs.str();
  EXPECT_FALSE(logs.str().empty()) << "the capture saw the backend's log lines";
  EXPECT_EQ(produced.find(key), std::string::npos) << produced;
  EXPECT_EQ(produced.find(key.substr(3, 12)), std::string::npos);
  unsetenv("DEMIAN_TEST_KEY");
}

TEST(OpenAi, MissingKeyGetsA401WithoutRetry) {
  setenv("DEMIAN_TEST_KEY2", "sk-right", 1);
  START_SERVER(server, {"--require-key-env", "DEMIAN_TEST_KEY2"});
  Fixture f;
  auto b = Make(Options(server));  // reads DEMIAN_TEST_UNSET_KEY: no key sent
  auto r = RunOne(*b, f.Request({"arm_pose"}, "x"));
  EXPECT_EQ(Only(r).status, AnnotationStatus::kFailed);
  EXPECT_EQ(r.attempts, 1);
  EXPECT_NE(Only(r).error.find("HTTP 401"), std::string::npos) << Only(r).error;
  unsetenv("DEMIAN_TEST_KEY2");
}

TEST(OpenAi, DestroyingTheBackendAnswersOutstandingRequests) {
  START_SERVER(server, {"--delay-ms", "5000"});
  Fixture f;
  OpenAiOptions o = Options(server);
  auto b = Make(o);
  std::mutex mu;
  std::vector<AnnotationReply> replies;
  for (int i = 0; i < 3; ++i) {
    b->Submit(f.Request({"arm_pose"}, std::to_string(i)), [&](AnnotationReply r) {
      std::lock_guard<std::mutex> lock(mu);
      replies.push_back(std::move(r));
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  b.reset();
  ASSERT_EQ(replies.size(), 3u);
  for (const auto& r : replies) EXPECT_NE(Only(r).error.find("cancelled"), std::string::npos);
}

TEST(OpenAi, RejectsBadOptions) {
  OpenAiOptions o;
  EXPECT_EQ(MakeOpenAiBackend(o).status().code(), StatusCode::kInvalidArgument);
  o.endpoints = {"localhost:8000/v1"};
  o.model = "m";
  auto r = MakeOpenAiBackend(o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not an http(s) base URL"), std::string::npos);
  o.endpoints = {"http://127.0.0.1:1/v1"};
  o.concurrency = 0;
  EXPECT_EQ(MakeOpenAiBackend(o).status().code(), StatusCode::kInvalidArgument);
}

TEST(StatusName, NamesEveryStatus) {
  EXPECT_STREQ(StatusName(AnnotationStatus::kOk), "ok");
  EXPECT_STREQ(StatusName(AnnotationStatus::kFailed), "failed");
  EXPECT_STREQ(StatusName(AnnotationStatus::kAbstained), "abstained");
  EXPECT_STREQ(StatusName(AnnotationStatus::kUnavailable), "unavailable");
}

}  // namespace openai_test
}  // namespace
}  // namespace demian::backend
