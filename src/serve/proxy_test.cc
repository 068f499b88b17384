// End-to-end tests of the proxy: a fake openpi policy server, the proxy, and robot clients, all
// in this process over loopback, speaking the real protocol.
#include "serve/proxy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "testing/fake_policy_server.h"
#include "serve/openpi_client.h"
#include "serve/openpi_codec.h"
#include "testing/testing.h"

namespace demian::serve {
namespace {
namespace proxy_test {

using std::chrono::milliseconds;

// Answers with "About <task>." after `delay`, and remembers when it answered.
class RecordingSource : public InstructionSource {
 public:
  explicit RecordingSource(milliseconds delay, std::string text = "") : delay_(delay), text_(std::move(text)) {}
  ~RecordingSource() override {
    for (auto& t : threads_) t.join();
  }
  void Ask(InstructorInput in, InstructorCallback done) override {
    std::lock_guard lock(mu_);  // Ask runs on several proxy threads at once
    inputs_.push_back(in);
    threads_.emplace_back([this, in = std::move(in), done = std::move(done)] {
      std::this_thread::sleep_for(delay_);
      {
        std::lock_guard lock(mu_);
        answered_at_.push_back(Clock::now());
      }
      done(std::optional<std::string>(text_.empty() ? "About " + in.task + "." : text_));
    });
  }
  std::string Describe() const override { return "recording"; }
  std::vector<Clock::time_point> answered_at() {
    std::lock_guard lock(mu_);
    return answered_at_;
  }
  std::vector<InstructorInput> inputs() {
    std::lock_guard lock(mu_);
    return inputs_;
  }

 private:
  milliseconds delay_;
  std::string text_;
  std::mutex mu_;
  std::vector<std::thread> threads_;
  std::vector<Clock::time_point> answered_at_;
  std::vector<InstructorInput> inputs_;
};

std::unique_ptr<FakePolicyServer> StartFake(FakePolicyOptions o = {}) {
  auto f = FakePolicyServer::Start(o);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return std::move(f).value();
}

std::unique_ptr<Proxy> StartProxy(ProxyOptions o, std::unique_ptr<InstructionSource> source) {
  o.listen_port = 0;
  auto p = Proxy::Start(std::move(o), std::move(source));
  EXPECT_TRUE(p.ok()) << p.status().ToString();
  return std::move(p).value();
}

std::string Url(const Proxy& p) { return "ws://127.0.0.1:" + std::to_string(p.port()); }

std::vector<nlohmann::json> ReadJsonl(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::string text = testing::ReadFile(path);
  size_t pos = 0;
  while (pos < text.size()) {
    size_t nl = text.find('\n', pos);
    if (nl == std::string::npos) nl = text.size();
    if (nl > pos) out.push_back(nlohmann::json::parse(text.substr(pos, nl - pos)));
    pos = nl + 1;
  }
  return out;
}

TEST(Proxy, OffModeIsAByteForByteRelay) {
  FakePolicyOptions fo;
  fo.metadata_json = R"({"robot": "panda", "action_horizon": 10})";
  auto fake = StartFake(fo);
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  auto proxy = StartProxy(po, nullptr);

  auto direct = OpenpiClient::Connect(fake->url());
  ASSERT_TRUE(direct.ok());
  auto via = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(via.ok()) << via.status().ToString();
  EXPECT_EQ((*via)->metadata(), (*direct)->metadata());  // the metadata frame comes first, unchanged

  std::string obs = MakeObservation("pick up the cube", 3, 64, 8, 1, {{"some/flag", true}});
  auto reply = (*via)->Infer(obs);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_EQ(fake->LastRawRequest(), obs);
  EXPECT_EQ(*reply, fake->LastRawReply());
}

TEST(Proxy, HealthzAnswersWithoutUpgrading) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  auto proxy = StartProxy(po, nullptr);
  namespace beast = boost::beast;
  namespace http = beast::http;
  boost::asio::io_context ioc;
  boost::asio::ip::tcp::socket s(ioc);
  s.connect({boost::asio::ip::make_address("127.0.0.1"), proxy->port()});
  http::request<http::empty_body> req(http::verb::get, "/healthz", 11);
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(s, buf, res);
  EXPECT_EQ(res.result_int(), 200);
  EXPECT_EQ(res.body(), "OK\n");
  EXPECT_EQ(fake->connections(), 0);  // no upstream connection for a health check
}

TEST(Proxy, ApiKeyIsRequiredWhenConfigured) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  po.api_key = "s3cret";
  auto proxy = StartProxy(po, nullptr);
  auto none = OpenpiClient::Connect(Url(*proxy));
  ASSERT_FALSE(none.ok());
  // The proxy answers 401 with a reason; the client passes both on.
  EXPECT_NE(none.status().message().find("HTTP 401"), std::string::npos) << none.status().message();
  EXPECT_NE(none.status().message().find("API key"), std::string::npos) << none.status().message();
  OpenpiClient::Options co;
  co.api_key = "wrong";
  EXPECT_FALSE(OpenpiClient::Connect(Url(*proxy), co).ok());
  co.api_key = "s3cret";
  auto ok = OpenpiClient::Connect(Url(*proxy), co);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_TRUE((*ok)->Infer(MakeObservation("t", 1, 8, 8, 0)).ok());
}

TEST(Proxy, AsyncNeverDelaysAControlStepAndSwitchesAtTheNextBoundary) {
  auto fake = StartFake();
  testing::TempDir dir("serve");
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kAsync;
  po.episode.replan_steps = 5;
  po.metrics_path = dir / "metrics.jsonl";
  auto source = std::make_unique<RecordingSource>(milliseconds(2000), "Grasp the cube from above.");
  RecordingSource* rec = source.get();
  auto proxy = StartProxy(po, std::move(source));

  RobotLoopOptions ro;
  ro.url = Url(*proxy);
  ro.rate_hz = 10;
  ro.replan_steps = 5;
  ro.steps = 36;
  ro.prompt = "pick up the red cube";
  auto report = RunRobotLoop(ro);
  ASSERT_TRUE(report.ok()) << report.status().ToString();

  // The control cadence is the robot's own: the 2 s instructor never shows in a step gap. A gap
  // is one period plus, at a chunk boundary, the policy's inference (a few ms here; ~0.1 s more
  // under ThreadSanitizer on a busy machine), so the bound is far below the instructor's 2 s.
  const double period = 0.1, jitter = 0.3;
  EXPECT_LT(report->first_step_delay_s, period + jitter) << report->ToJson().dump();
  EXPECT_LT(report->max_gap_s(), period + jitter) << report->ToJson().dump();
  EXPECT_LT(report->ToJson()["gap_s"]["p50"].get<double>(), 1.2 * period) << report->ToJson().dump();

  // The prompt switches at the first request the proxy reads after the answer, and stays
  // switched. The policy server's receive time is a little after the proxy's read, so one
  // request received after the answer may still carry the plain prompt: the one that was
  // already on its way upstream when the answer came (seen under ThreadSanitizer's slowdown).
  auto answers = rec->answered_at();
  ASSERT_EQ(answers.size(), 1u);
  auto received = fake->Requests();
  ASSERT_EQ(received.size(), 8u);
  int first_annotated = -1;
  int plain_after_answer = 0;
  for (size_t i = 0; i < received.size(); ++i) {
    const bool annotated = received[i].prompt == "pick up the red cube Grasp the cube from above.";
    if (first_annotated < 0 && annotated) first_annotated = static_cast<int>(i);
    if (first_annotated < 0) {
      EXPECT_EQ(received[i].prompt, "pick up the red cube") << i;
      if (received[i].received >= answers[0]) ++plain_after_answer;
    } else {
      EXPECT_TRUE(annotated) << i << ": " << received[i].prompt;
    }
  }
  ASSERT_GE(first_annotated, 0);
  EXPECT_GE(received[first_annotated].received, answers[0]);  // never before the answer exists
  EXPECT_LE(plain_after_answer, 1);                          // the next boundary, not later
  ASSERT_GE(first_annotated, 3);  // 2 s at one request per 0.5 s
  EXPECT_LE(first_annotated, 5);
  // The robot saw the same prompts (echoed by the policy), so the client needed no change.
  EXPECT_EQ(report->prompts[first_annotated], received[first_annotated].prompt);

  proxy->Stop();
  auto lines = ReadJsonl(po.metrics_path);
  ASSERT_EQ(lines.size(), 1u);
  const auto& m = lines[0];
  EXPECT_EQ(m["mode"], "async");
  EXPECT_EQ(m["requests"], 8);
  EXPECT_EQ(m["injected_request"], first_annotated);
  EXPECT_EQ(m["injected_step"], first_annotated * 5);
  EXPECT_GE(m["instructor_latency_s"].get<double>(), 1.95);
  EXPECT_LT(m["instructor_latency_s"].get<double>(), 3.0);
  EXPECT_GE(m["injected_wall_s"].get<double>(), m["instructor_latency_s"].get<double>());
  EXPECT_EQ(m["overhead_ms"]["n"], 8);
  auto summary = proxy->Summary();
  EXPECT_EQ(summary["episodes"], 1);
  EXPECT_EQ(summary["instructor"]["ok"], 1);
  EXPECT_EQ(summary["injected_step"]["median"].get<double>(), first_annotated * 5.0);
}

TEST(Proxy, SyncDelaysOnlyTheFirstStep) {
  auto fake = StartFake();
  testing::TempDir dir("serve");
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kSync;
  po.episode.replan_steps = 5;
  po.metrics_path = dir / "metrics.jsonl";
  auto proxy = StartProxy(po, std::make_unique<RecordingSource>(milliseconds(2000), "Approach from the left."));
  RobotLoopOptions ro;
  ro.url = Url(*proxy);
  ro.rate_hz = 10;
  ro.replan_steps = 5;
  ro.steps = 16;
  auto report = RunRobotLoop(ro);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_GE(report->first_step_delay_s, 1.95);
  EXPECT_LT(report->max_gap_s(), 0.1 + 0.3) << report->ToJson().dump();  // later steps: no wait (see above)
  for (const auto& p : report->prompts) EXPECT_EQ(p, ro.prompt + " Approach from the left.");
  proxy->Stop();
  auto lines = ReadJsonl(po.metrics_path);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0]["injected_step"], 0);
  EXPECT_EQ(lines[0]["injected_request"], 0);
}

TEST(Proxy, SyncGivesUpAfterTheTimeoutAndKeepsTheTaskPrompt) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kSync;
  po.instructor_timeout = milliseconds(300);
  auto proxy = StartProxy(po, std::make_unique<RecordingSource>(milliseconds(1500)));
  auto client = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(client.ok());
  auto t0 = Clock::now();
  ASSERT_TRUE((*client)->Infer(MakeObservation("stack the blocks", 1, 8, 8, 0)).ok());
  double waited = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_GE(waited, 0.28);
  EXPECT_LT(waited, 1.2);
  EXPECT_EQ(fake->Requests().at(0).prompt, "stack the blocks");
  EXPECT_EQ(proxy->Summary()["instructor"]["timeout"], 1);
}

PhaseTable CoffeePhases() {
  return *PhaseTable::Parse(R"({"make coffee": ["pick the mug", "place the mug", "press start"]})", "test");
}

TEST(Proxy, DynamicSwitchesPhasesOnTheDoneFlag) {
  FakePolicyOptions fo;
  fo.done_key = "done";
  fo.done_every = 2;
  auto fake = StartFake(fo);
  testing::TempDir dir("serve");
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  po.episode.composite = CompositeMode::kDynamic;
  po.episode.trigger.done_key = "done";
  po.phases = CoffeePhases();
  po.metrics_path = dir / "metrics.jsonl";
  auto proxy = StartProxy(po, nullptr);
  RobotLoopOptions ro;
  ro.url = Url(*proxy);
  ro.rate_hz = 100;
  ro.replan_steps = 1;
  ro.steps = 7;
  ro.prompt = "make coffee";
  auto report = RunRobotLoop(ro);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  // Replies 1, 3, 5 (0-based) carry done=1.0; the next request carries the next phase.
  EXPECT_EQ(report->prompts, (std::vector<std::string>{"pick the mug", "pick the mug", "place the mug", "place the mug",
                                                       "press start", "press start", "press start"}));
  proxy->Stop();
  auto lines = ReadJsonl(po.metrics_path);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0]["phases"]["reached"], 3);
  EXPECT_EQ(lines[0]["phases"]["switches"][0]["request"], 2);
  EXPECT_EQ(lines[0]["phases"]["switches"][1]["request"], 4);
}

TEST(Proxy, DynamicSwitchesOnAnObservationConditionAndRemovesTheResetKey) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  po.episode.composite = CompositeMode::kDynamic;
  po.episode.trigger.observation_key = "subgoal_done";
  po.phases = CoffeePhases();
  auto proxy = StartProxy(po, nullptr);
  RobotLoopOptions ro;
  ro.url = Url(*proxy);
  ro.rate_hz = 100;
  ro.replan_steps = 1;
  ro.steps = 6;
  ro.prompt = "make coffee";
  ro.trigger_key = "subgoal_done";
  ro.trigger_requests = {2};
  ro.reset_requests = {4};
  auto report = RunRobotLoop(ro);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  // The reset at request 4 starts a new episode: back to phase 1.
  EXPECT_EQ(report->prompts, (std::vector<std::string>{"pick the mug", "pick the mug", "place the mug", "place the mug",
                                                       "pick the mug", "pick the mug"}));
  for (const auto& r : fake->Requests()) {
    EXPECT_EQ(std::count(r.keys.begin(), r.keys.end(), "demian/reset"), 0);
    EXPECT_EQ(std::count(r.keys.begin(), r.keys.end(), "subgoal_done"), 1);  // other keys pass through
  }
  proxy->Stop();
  EXPECT_EQ(proxy->Summary()["episodes"], 2);
}

TEST(Proxy, InstructorSeesTheConfiguredImagesAndTheTask) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kAsync;
  po.image_keys = {"observation/wrist_image", "observation/image"};
  auto source = std::make_unique<RecordingSource>(milliseconds(0));
  RecordingSource* rec = source.get();
  auto proxy = StartProxy(po, std::move(source));
  auto client = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE((*client)->Infer(MakeObservation("wipe the table", 3, 32, 8, 0)).ok());
  auto inputs = rec->inputs();
  ASSERT_EQ(inputs.size(), 1u);
  EXPECT_EQ(inputs[0].task, "wipe the table");
  ASSERT_EQ(inputs[0].images.size(), 2u);
  EXPECT_EQ(inputs[0].images[0].width, 32);
  EXPECT_EQ(inputs[0].images[0].height, 32);
  // Automatic selection finds all three cameras.
  po.image_keys.clear();
  auto source2 = std::make_unique<RecordingSource>(milliseconds(0));
  RecordingSource* rec2 = source2.get();
  auto proxy2 = StartProxy(po, std::move(source2));
  auto client2 = OpenpiClient::Connect(Url(*proxy2));
  ASSERT_TRUE(client2.ok());
  ASSERT_TRUE((*client2)->Infer(MakeObservation("wipe the table", 3, 16, 8, 0)).ok());
  ASSERT_EQ(rec2->inputs().size(), 1u);
  EXPECT_EQ(rec2->inputs()[0].images.size(), 3u);
}

TEST(Proxy, MalformedRequestsGetOpenpisErrorForm) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  po.max_frame_bytes = 64 * 1024;
  auto proxy = StartProxy(po, nullptr);
  struct Case {
    std::string name, frame, expect;
  };
  std::string int_prompt = std::string("\x81\xa6prompt\x05", 9);
  std::vector<Case> cases = {
      {"garbage", std::string("\xc1\x00\x01", 3), "reserved byte"},
      {"not a map", std::string("\x92\x01\x02", 3), "expected a msgpack map"},
      {"prompt type", int_prompt, "\"prompt\" must be a str"},
      {"oversized", MakeObservation("t", 3, 224, 8, 0), "exceeds the limit of 65536 bytes"},
  };
  for (const auto& c : cases) {
    auto client = OpenpiClient::Connect(Url(*proxy));
    ASSERT_TRUE(client.ok()) << c.name;
    auto r = (*client)->Infer(c.frame);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << c.name << ": " << r.status().message();
    EXPECT_EQ((*client)->close_code(), 1011) << c.name;
  }
  // The proxy keeps serving.
  auto client = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(client.ok());
  EXPECT_TRUE((*client)->Infer(MakeObservation("t", 1, 8, 8, 0)).ok());
  EXPECT_EQ(proxy->Summary()["bad_requests"], 4);
}

TEST(Proxy, UpstreamDownGivesTheErrorForm) {
  int dead_port;
  {
    auto fake = StartFake();
    dead_port = fake->port();
  }  // stopped: nothing listens there now
  ProxyOptions po;
  po.upstream = "ws://127.0.0.1:" + std::to_string(dead_port);
  po.episode.mode = InjectionMode::kOff;
  auto proxy = StartProxy(po, nullptr);
  auto client = OpenpiClient::Connect(Url(*proxy));
  ASSERT_FALSE(client.ok());
  EXPECT_NE(client.status().message().find("close code 1011"), std::string::npos) << client.status().message();
  EXPECT_NE(client.status().message().find("cannot connect to upstream"), std::string::npos) << client.status().message();
}

TEST(Proxy, AnUpstreamThatWantsAKeySaysSo) {
  auto fake = StartFake();
  ProxyOptions guarded;
  guarded.upstream = fake->url();
  guarded.episode.mode = InjectionMode::kOff;
  guarded.api_key = "upstream-key";
  auto upstream = StartProxy(guarded, nullptr);
  ProxyOptions po;
  po.upstream = Url(*upstream);
  po.episode.mode = InjectionMode::kOff;
  auto proxy = StartProxy(po, nullptr);
  auto client = OpenpiClient::Connect(Url(*proxy));
  ASSERT_FALSE(client.ok());
  EXPECT_NE(client.status().message().find("close code 1011"), std::string::npos) << client.status().message();
  EXPECT_NE(client.status().message().find("HTTP 401"), std::string::npos) << client.status().message();
  // With the key configured, the same chain works.
  po.upstream_api_key = "upstream-key";
  auto keyed = StartProxy(po, nullptr);
  auto ok = OpenpiClient::Connect(Url(*keyed));
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_TRUE((*ok)->Infer(MakeObservation("t", 1, 8, 8, 0)).ok());
}

TEST(Proxy, UpstreamDropAffectsOnlyThatClientAndNewClientsReconnect) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kOff;
  auto proxy = StartProxy(po, nullptr);
  auto a = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE((*a)->Infer(MakeObservation("a", 1, 8, 8, 0)).ok());
  auto b = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE((*b)->Infer(MakeObservation("b", 1, 8, 8, 0)).ok());
  ASSERT_TRUE(fake->DropConnection(1));  // a's upstream connection
  auto ra = (*a)->Infer(MakeObservation("a", 1, 8, 8, 1));
  ASSERT_FALSE(ra.ok());
  EXPECT_NE(ra.status().message().find("upstream"), std::string::npos) << ra.status().message();
  EXPECT_EQ((*a)->close_code(), 1011);
  EXPECT_TRUE((*b)->Infer(MakeObservation("b", 1, 8, 8, 1)).ok());
  auto c = OpenpiClient::Connect(Url(*proxy));
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE((*c)->Infer(MakeObservation("c", 1, 8, 8, 0)).ok());
  EXPECT_EQ(fake->connections(), 3);
}

TEST(Proxy, UpstreamErrorFramesAreRelayed) {
  // An upstream that answers with openpi's error form (a text frame with the traceback, then
  // close 1011) instead of its metadata: the client gets the same text and 1011.
  namespace beast = boost::beast;
  namespace websocket = beast::websocket;
  boost::asio::io_context ioc;
  boost::asio::ip::tcp::acceptor acc(ioc, {boost::asio::ip::make_address("127.0.0.1"), 0});
  std::thread upstream([&] {
    boost::asio::ip::tcp::socket s(ioc);
    acc.accept(s);
    websocket::stream<boost::asio::ip::tcp::socket> ws(std::move(s));
    ws.accept();
    ws.text(true);
    ws.write(boost::asio::buffer(std::string("Traceback: model failed to load")));
    beast::error_code ec;
    ws.close(websocket::close_code::internal_error, ec);
  });
  ProxyOptions po;
  po.upstream = "ws://127.0.0.1:" + std::to_string(acc.local_endpoint().port());
  po.episode.mode = InjectionMode::kOff;
  auto proxy = StartProxy(po, nullptr);
  auto client = OpenpiClient::Connect(Url(*proxy));
  upstream.join();
  ASSERT_FALSE(client.ok());
  EXPECT_NE(client.status().message().find("Traceback: model failed to load"), std::string::npos)
      << client.status().message();
  EXPECT_NE(client.status().message().find("close code 1011"), std::string::npos);
}

TEST(Proxy, ManyClientsKeepTheirOwnEpisodes) {
  auto fake = StartFake();
  ProxyOptions po;
  po.upstream = fake->url();
  po.episode.mode = InjectionMode::kAsync;
  auto proxy = StartProxy(po, std::make_unique<RecordingSource>(milliseconds(100)));
  const int kClients = 4;
  std::vector<Result<RobotLoopReport>> reports(kClients, Status::Internal("not run"));
  std::vector<std::thread> threads;
  for (int i = 0; i < kClients; ++i) {
    threads.emplace_back([&, i] {
      RobotLoopOptions ro;
      ro.url = Url(*proxy);
      ro.rate_hz = 50;
      ro.replan_steps = 2;
      ro.steps = 20;
      ro.cameras = 1;
      ro.image_size = 32;
      ro.prompt = "task " + std::to_string(i);
      reports[i] = RunRobotLoop(ro);
    });
  }
  for (auto& t : threads) t.join();
  for (int i = 0; i < kClients; ++i) {
    ASSERT_TRUE(reports[i].ok()) << reports[i].status().ToString();
    const auto& prompts = reports[i]->prompts;
    const std::string task = "task " + std::to_string(i);
    EXPECT_EQ(prompts.front(), task);
    EXPECT_EQ(prompts.back(), task + " About " + task + ".");
  }
  proxy->Stop();
  EXPECT_EQ(proxy->Summary()["episodes"], kClients);
}

}  // namespace proxy_test
}  // namespace
}  // namespace demian::serve
