// Tests of the learned instructor (learned_instructor/instructor.h, instructor_server.h) on a toy
// SFT directory written here: three tasks, one of them an abstain task, solid-colour frames. The
// model is tiny (one layer, width 32) so training takes a few seconds.
#include "learned_instructor/instructor.h"

#include <curl/curl.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "common/base64.h"
#include "learned_instructor/instructor_server.h"
#include "serve/openpi_client.h"
#include "testing/fake_policy_server.h"
#include "testing/testing.h"
#include "video/frames.h"

namespace demian::learned_instructor {
namespace {
namespace instructor_test {

namespace fs = std::filesystem;
using demian::testing::TempDir;

struct ToyTask {
  std::string task, target;
  uint8_t r, g, b;
};

const std::vector<ToyTask>& ToyTasks() {
  static const std::vector<ToyTask> t = {
      {"pick up the red cube", "Move the gripper left. Then close it on the cube.", 200, 30, 30},
      {"push the blue block", "", 30, 30, 200},  // abstain
      {"open the drawer", "Reach forward to the handle.", 30, 200, 30},
  };
  return t;
}

Image Solid(int size, uint8_t r, uint8_t g, uint8_t b) {
  Image im;
  im.width = im.height = size;
  for (int i = 0; i < size * size; ++i) im.rgb.insert(im.rgb.end(), {r, g, b});
  return im;
}

// Noise frames: the task text, not the pixels, tells the toy tasks apart, so an answer does not
// depend on what a client's camera shows.
Image Noise(int size, uint32_t seed) {
  Image im;
  im.width = im.height = size;
  uint32_t x = seed * 2654435761u + 1;
  for (int i = 0; i < size * size * 3; ++i) {
    x = x * 1664525u + 1013904223u;
    im.rgb.push_back(static_cast<uint8_t>(x >> 24));
  }
  return im;
}

// messages.jsonl + examples.jsonl + images/, as demian sft writes them: `per_task` episodes a task.
void WriteToySft(const fs::path& dir, int per_task) {
  fs::create_directories(dir / "images");
  std::ofstream msgs(dir / "messages.jsonl"), meta(dir / "examples.jsonl");
  int64_t episode = 0;
  for (int k = 0; k < per_task; ++k) {
    for (const auto& t : ToyTasks()) {
      nlohmann::json content = nlohmann::json::array();
      for (int f = 0; f < 3; ++f) {
        char name[64];
        std::snprintf(name, sizeof name, "images/ep%06lld_f000000_%d.jpg", static_cast<long long>(episode), f);
        auto jpeg = video::EncodeJpeg(Noise(16, static_cast<uint32_t>(episode * 3 + f)), 90);
        testing::WriteFile((dir / name).string(), *jpeg);
        content.push_back({{"type", "image_url"}, {"image_url", {{"url", name}}}});
      }
      content.push_back({{"type", "text"}, {"text", t.task}});
      nlohmann::json m = {
          {"messages", {{{"role", "user"}, {"content", content}}, {{"role", "assistant"}, {"content", t.target}}}}};
      msgs << m.dump() << "\n";
      nlohmann::json captions = {{"physical_motion", t.target.empty() ? "The arm pushes." : t.target},
                                 {"scene_composition", "A " + t.task.substr(t.task.rfind(' ') + 1) + " on a table."}};
      meta << nlohmann::json{{"episode", episode},          {"task", t.task},
                             {"reward_task", t.task},       {"aspect", t.target.empty() ? "" : "physical_motion"},
                             {"abstain", t.target.empty()}, {"best_aspects", {"physical_motion"}},
                             {"captions", captions}}
                  .dump()
           << "\n";
      ++episode;
    }
  }
}

InstructorTrainOptions ToyOptions(const fs::path& sft, const fs::path& out) {
  InstructorTrainOptions o;
  o.sft = sft.string();
  o.out = out.string();
  o.steps = 120;
  o.batch = 8;
  o.lr = 3e-3;
  o.warmup = 10;
  o.threads = 1;
  o.log_every = 10;
  o.checkpoint_every = 60;
  o.model.image_size = 16;
  o.model.image_grid = 2;
  o.model.width = 32;
  o.model.layers = 1;
  o.model.heads = 2;
  o.model.task_tokens = 8;
  o.model.caption_tokens = 16;
  return o;
}

std::vector<Image> Frames(const ToyTask& t) { return {Solid(16, t.r, t.g, t.b)}; }

// One toy checkpoint for the whole file (trained once per process).
struct Toy {
  std::string checkpoint;
  Result<InstructorTrainSummary> summary = Status::Internal("not trained");
};
const Toy& ToyModel() {
  static TempDir* dir = new TempDir("instructor-toy");  // leaked: outlives every test
  static Toy toy = [] {
    Toy t;
    WriteToySft(dir->path() / "sft", 4);
    t.summary = TrainInstructor(ToyOptions(dir->path() / "sft", dir->path() / "ckpt"));
    t.checkpoint = (dir->path() / "ckpt").string();
    return t;
  }();
  return toy;
}
const std::string& ToyCheckpoint() { return ToyModel().checkpoint; }

TEST(InstructorTest, CaptionPiecesKeepCaseAndPunctuation) {
  auto p = CaptionPieces("Move 0.5 m left.  Then close!");
  EXPECT_EQ(p, (std::vector<std::string>{" Move", " 0", ".", "5", " m", " left", ".", " Then", " close", "!"}));
  EXPECT_EQ(JoinPieces(p), "Move 0.5 m left. Then close!");
  EXPECT_TRUE(CaptionPieces("").empty());
  EXPECT_DOUBLE_EQ(RougeL("", ""), 1.0);
  EXPECT_DOUBLE_EQ(RougeL("the cube", "the cube"), 1.0);
  EXPECT_DOUBLE_EQ(RougeL("a", ""), 0.0);
  EXPECT_EQ(ParaphraseTask("Pick up the red cube"), "please grab the red block");
}

TEST(InstructorTest, LossFallsAndAnAbstainTaskGetsAnEmptyAnswer) {
  const auto& s = ToyModel().summary;
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->examples, 12);
  EXPECT_LT(s->last_loss, 0.5 * s->first_loss) << "first " << s->first_loss << " last " << s->last_loss;
  auto ins = LearnedInstructor::Load(ToyCheckpoint(), {1});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  EXPECT_EQ((*ins)->step(), 120);
  for (const auto& t : ToyTasks()) {
    auto g = (*ins)->Answer(t.task, Frames(t));
    ASSERT_TRUE(g.ok()) << g.status().ToString();
    EXPECT_EQ(g->text, t.target) << t.task;
    EXPECT_GT(g->prompt_tokens, 0);
  }
}

TEST(InstructorTest, CheckpointRoundTripsAndResumeEqualsAnUninterruptedRun) {
  TempDir dir("instructor-resume");
  WriteToySft(dir.path() / "sft", 2);
  auto o = ToyOptions(dir.path() / "sft", dir.path() / "resumed");
  o.steps = 40;
  o.checkpoint_every = 20;
  o.stop_at = 20;
  auto first = TrainInstructor(o);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->steps, 20);
  o.stop_at = 0;
  auto second = TrainInstructor(o);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  EXPECT_EQ(second->resumed_from, 20);
  auto whole = o;
  whole.out = (dir.path() / "whole").string();
  auto w = TrainInstructor(whole);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_DOUBLE_EQ(second->last_loss, w->last_loss);
  // Same weights: the same answers from both, and from two loads of one checkpoint.
  auto a = LearnedInstructor::Load(o.out, {1});
  auto b = LearnedInstructor::Load(whole.out, {1});
  ASSERT_TRUE(a.ok() && b.ok());
  for (const auto& t : ToyTasks())
    EXPECT_EQ((*a)->Answer(t.task, Frames(t))->text, (*b)->Answer(t.task, Frames(t))->text);
  // Other data in the same directory is refused.
  auto other = o;
  other.model.width = 16;
  EXPECT_EQ(TrainInstructor(other).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(LearnedInstructor::Load((dir.path() / "sft").string()).status().code(), StatusCode::kNotFound);
}

// dpo_trl.jsonl beside the toy SFT data: the target is chosen over a generic caption, and on the
// abstain task silence over a caption.
void WriteToyDpo(const fs::path& dir, int per_task) {
  std::ofstream out(dir / "dpo_trl.jsonl");
  int64_t episode = 0;
  for (int k = 0; k < per_task; ++k)
    for (const auto& t : ToyTasks()) {
      std::vector<std::string> images;
      for (int f = 0; f < 3; ++f) {
        char name[64];
        std::snprintf(name, sizeof name, "images/ep%06lld_f000000_%d.jpg", static_cast<long long>(episode), f);
        images.push_back(name);
      }
      const std::string rejected = t.target.empty() ? "The arm pushes the block." : "The arm waves.";
      auto turn = [](const std::string& text) {
        return nlohmann::json::array({{{"role", "assistant"}, {"content", {{{"type", "text"}, {"text", text}}}}}});
      };
      out << nlohmann::json{{"images", images},
                            {"prompt",
                             {{{"role", "user"},
                               {"content", {{{"type", "image"}}, {{"type", "text"}, {"text", t.task}}}}}}},
                            {"chosen", turn(t.target)},
                            {"rejected", turn(rejected)}}
                 .dump()
          << "\n";
      ++episode;
    }
}

TEST(InstructorTest, DpoTrainsAgainstTheFrozenSftModel) {
  TempDir dir("instructor-dpo");
  const fs::path sft = fs::path(ToyCheckpoint()).parent_path() / "sft";
  WriteToyDpo(sft, 4);
  auto o = ToyOptions(sft, dir.path() / "dpo");
  o.recipe = "dpo";
  o.steps = 30;
  o.warmup = 0;
  o.lr = 1e-3;
  o.log_every = 1;  // first_loss is step 1's: the policy still equals the reference
  auto missing_ref = TrainInstructor(o);
  EXPECT_EQ(missing_ref.status().code(), StatusCode::kInvalidArgument);
  o.reference = ToyCheckpoint();
  auto s = TrainInstructor(o);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->examples, 12);
  EXPECT_NEAR(s->first_loss, std::log(2.0), 1e-4);  // -log sigmoid(0)
  EXPECT_LT(s->last_loss, s->first_loss);
  auto ins = LearnedInstructor::Load(o.out, {1});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  EXPECT_EQ((*ins)->Answer(ToyTasks()[1].task, Frames(ToyTasks()[1]))->text, "");
}

std::string DataUrl(const Image& im) { return "data:image/jpeg;base64," + Base64Encode(*video::EncodeJpeg(im, 90)); }

nlohmann::json ChatBody(const std::string& task, const std::vector<Image>& images) {
  nlohmann::json content = nlohmann::json::array();
  for (const auto& im : images) content.push_back({{"type", "image_url"}, {"image_url", {{"url", DataUrl(im)}}}});
  content.push_back({{"type", "text"}, {"text", task}});
  return {{"model", "m"}, {"messages", {{{"role", "user"}, {"content", content}}}}, {"temperature", 0}};
}

TEST(InstructorServerTest, AnswersChatCompletionsAndRejectsMalformedRequests) {
  auto ins = LearnedInstructor::Load(ToyCheckpoint(), {1});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  InstructorServerOptions so;
  const auto& red = ToyTasks()[0];
  auto ok = HandleInstructorRequest(**ins, so, "POST", "/v1/chat/completions", ChatBody(red.task, Frames(red)).dump());
  ASSERT_EQ(ok.status, 200) << ok.body;
  auto reply = nlohmann::json::parse(ok.body);
  EXPECT_EQ(reply["object"], "chat.completion");
  EXPECT_EQ(reply["choices"][0]["message"]["content"], red.target);
  EXPECT_GT(reply["usage"]["prompt_tokens"].get<int>(), 0);
  EXPECT_EQ(reply["usage"]["total_tokens"].get<int>(),
            reply["usage"]["prompt_tokens"].get<int>() + reply["usage"]["completion_tokens"].get<int>());
  auto abstain = HandleInstructorRequest(**ins, so, "POST", "/v1/chat/completions",
                                         ChatBody(ToyTasks()[1].task, Frames(ToyTasks()[1])).dump());
  EXPECT_EQ(nlohmann::json::parse(abstain.body)["choices"][0]["message"]["content"], "");

  auto expect_error = [&](const std::string& method, const std::string& target, const std::string& body, int status) {
    auto a = HandleInstructorRequest(**ins, so, method, target, body);
    EXPECT_EQ(a.status, status) << body.substr(0, 80);
    auto j = nlohmann::json::parse(a.body, nullptr, false);
    ASSERT_TRUE(j.is_object() && j.contains("error")) << a.body;
    EXPECT_TRUE(j["error"]["message"].is_string());
    EXPECT_TRUE(j["error"]["type"].is_string());
  };
  expect_error("POST", "/v1/chat/completions", "not json", 400);
  expect_error("POST", "/v1/chat/completions", R"({"messages": []})", 400);
  expect_error("POST", "/v1/chat/completions", R"({"messages": [{"role": "system", "content": "x"}]})", 400);
  expect_error("POST", "/v1/chat/completions", ChatBody(red.task, std::vector<Image>(4, Frames(red)[0])).dump(), 400);
  auto http_image = ChatBody(red.task, {});
  http_image["messages"][0]["content"].insert(http_image["messages"][0]["content"].begin(),
                                              {{"type", "image_url"}, {"image_url", {{"url", "http://x/a.jpg"}}}});
  expect_error("POST", "/v1/chat/completions", http_image.dump(), 400);
  auto streamed = ChatBody(red.task, {});
  streamed["stream"] = true;
  expect_error("POST", "/v1/chat/completions", streamed.dump(), 400);
  expect_error("POST", "/v1/chat/completions", ChatBody(std::string(5000, 'a'), {}).dump(), 400);
  expect_error("GET", "/v1/chat/completions", "", 405);
  expect_error("GET", "/nope", "", 404);

  // Over the network: /healthz, and a body over the limit gets 413.
  so.port = 0;
  so.max_body_bytes = 1 << 16;
  auto server = InstructorServer::Start(**ins, so);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  EXPECT_NE(testing::HttpGet((*server)->port(), "/healthz").find("\"ok\""), std::string::npos);
  CURL* curl = curl_easy_init();
  const std::string url = "http://127.0.0.1:" + std::to_string((*server)->port()) + "/v1/chat/completions";
  const std::string big = ChatBody(std::string(100000, 'a'), {}).dump();
  std::string body;
  curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
  curl_easy_setopt(curl, CURLOPT_POSTFIELDS, big.c_str());
  curl_easy_setopt(
      curl, CURLOPT_WRITEFUNCTION, +[](char* p, size_t s, size_t n, void* u) {
        static_cast<std::string*>(u)->append(p, s * n);
        return s * n;
      });
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &body);
  ASSERT_EQ(curl_easy_perform(curl), CURLE_OK);
  long code = 0;
  curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &code);
  curl_easy_cleanup(curl);
  EXPECT_EQ(code, 413);
  EXPECT_NE(body.find("error"), std::string::npos);
}

// `demian serve --instructor learned` starts demian-learn instructor-server and splices its answer.
TEST(InstructorServeTest, ServeSplicesTheLearnedCaption) {
  auto fake = serve::FakePolicyServer::Start({});
  ASSERT_TRUE(fake.ok());
  testing::Background serve({testing::DemianBin(), "serve", "--upstream", (*fake)->url(), "--listen", "127.0.0.1:0",
                             "--instructor", "learned", "--checkpoint", ToyCheckpoint(), "--replan-steps", "2"});
  std::string line = serve.ReadLine(120000);
  ASSERT_FALSE(line.empty()) << "demian serve did not report listening";
  auto ready = nlohmann::json::parse(line);
  serve::RobotLoopOptions ro;
  ro.url = "ws://127.0.0.1:" + std::to_string(ready["port"].get<int>());
  ro.rate_hz = 20;
  ro.replan_steps = 2;
  ro.steps = 40;
  ro.cameras = 1;
  ro.image_size = 16;
  ro.prompt = ToyTasks()[0].task;
  auto report = serve::RunRobotLoop(ro);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->prompts.back(), ro.prompt + " " + ToyTasks()[0].target);
  EXPECT_EQ(serve.Stop(SIGTERM), 0);

  // demian instruct --backend learned: the same answer on the command line; nothing on abstain.
  auto r = testing::RunDemian(
      {"instruct", "--backend", "learned", "--checkpoint", ToyCheckpoint(), "--task", ToyTasks()[0].task});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, ToyTasks()[0].target + "\n");
  r = testing::RunDemian(
      {"instruct", "--backend", "learned", "--checkpoint", ToyCheckpoint(), "--task", ToyTasks()[1].task});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "");
  // --evaluate on every example of the training SFT directory (nothing was held out).
  r = testing::RunDemian({"instruct", "--evaluate", "--backend", "learned", "--checkpoint", ToyCheckpoint(), "--all"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto ev = nlohmann::json::parse(r.out);
  EXPECT_EQ(ev["examples"], 12);
  EXPECT_DOUBLE_EQ(ev["abstain_recall"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(ev["exact_match"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(ev["aspect_agreement"].get<double>(), 1.0);
  EXPECT_TRUE(ev["paraphrased"].is_object());
}

}  // namespace instructor_test
}  // namespace
}  // namespace demian::learned_instructor
