// instructor_bench: the learned instructor's training speed and per-answer latency on this machine.
//
// Writes a synthetic SFT directory (--tasks tasks, --episodes episodes each, three 128x128 frames,
// captions of two sentences and ~25 words, as `demian annotate` writes them; one task in four
// abstains), trains the default model (learned_instructor/instructor.h) for --steps steps, then
// times --requests answers: direct (LearnedInstructor::Answer) and over the chat-completions server on
// loopback (frames as JPEG data: URLs, as `demian serve --instructor learned` sends them).
// Prints one JSON object: training steps/s and seconds, answer latency p50/p99 in ms (direct and
// over HTTP), mean completion tokens.
//
//   instructor_bench [--steps 200] [--threads 1] [--requests 100] [--out DIR]
#include <curl/curl.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/base64.h"
#include "common/log.h"
#include "learn/runtime.h"
#include "learned_instructor/instructor.h"
#include "learned_instructor/instructor_server.h"
#include "video/frames.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using demian::Image;

double Pct(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[static_cast<size_t>(q * (v.size() - 1) + 0.5)];
}

Image Frame(int task, int episode, int k) {
  Image im;
  im.width = im.height = 128;
  im.rgb.resize(128 * 128 * 3);
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 128; ++x) {
      uint8_t* p = im.rgb.data() + (y * 128 + x) * 3;
      p[0] = static_cast<uint8_t>(40 * task + x);
      p[1] = static_cast<uint8_t>(20 * episode + y);
      p[2] = static_cast<uint8_t>(60 * k + (x ^ y));
    }
  return im;
}

const char* kObjects[] = {"cube", "bowl", "drawer", "mug", "lid", "block", "cup", "box"};

std::string Caption(int task) {
  std::string o = kObjects[task % 8];
  return "The gripper moves 0.2 m to the left and lowers towards the " + o +
         " on the table. Then it closes slowly and lifts the " + o + " about 5 cm.";
}

std::string Task(int task) { return std::string("pick up the ") + kObjects[task % 8] + " and place it in the tray"; }

void WriteSft(const fs::path& dir, int tasks, int episodes) {
  fs::create_directories(dir / "images");
  std::ofstream msgs(dir / "messages.jsonl");
  int ep = 0;
  for (int e = 0; e < episodes; ++e)
    for (int t = 0; t < tasks; ++t, ++ep) {
      nlohmann::json content = nlohmann::json::array();
      for (int k = 0; k < 3; ++k) {
        char name[64];
        std::snprintf(name, sizeof name, "images/ep%06d_f000000_%d.jpg", ep, k);
        std::ofstream(dir / name, std::ios::binary) << *demian::video::EncodeJpeg(Frame(t, e, k), 90);
        content.push_back({{"type", "image_url"}, {"image_url", {{"url", name}}}});
      }
      content.push_back({{"type", "text"}, {"text", Task(t)}});
      const std::string target = t % 4 == 3 ? "" : Caption(t);
      msgs << nlohmann::json{{"messages",
                              {{{"role", "user"}, {"content", content}}, {{"role", "assistant"}, {"content", target}}}}}
                  .dump()
           << "\n";
    }
}

size_t Append(char* p, size_t s, size_t n, void* u) {
  static_cast<std::string*>(u)->append(p, s * n);
  return s * n;
}

}  // namespace

int main(int argc, char** argv) {
  demian::learn::RelaunchWithPassiveOpenMp(argc, argv);
  demian::InitLogging();
  CLI::App app{"Training speed and answer latency of the learned instructor"};
  int64_t steps = 200;
  int threads = 1, requests = 100, tasks = 8, episodes = 6;
  std::string out = (fs::temp_directory_path() / "demian-instructor-bench").string();
  app.add_option("--steps", steps, "training steps")->capture_default_str();
  app.add_option("--threads", threads, "LibTorch threads")->capture_default_str();
  app.add_option("--requests", requests, "answers timed (direct and over HTTP each)")->capture_default_str();
  app.add_option("--tasks", tasks, "synthetic tasks")->capture_default_str();
  app.add_option("--episodes", episodes, "episodes per task")->capture_default_str();
  app.add_option("--out", out, "work directory (replaced)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  fs::remove_all(out);
  WriteSft(fs::path(out) / "sft", tasks, episodes);
  demian::learned_instructor::InstructorTrainOptions o;
  o.sft = (fs::path(out) / "sft").string();
  o.out = (fs::path(out) / "ckpt").string();
  o.steps = steps;
  o.threads = threads;
  o.checkpoint_every = steps;
  o.log_every = std::max<int64_t>(1, steps / 4);
  auto s = demian::learned_instructor::TrainInstructor(o);
  if (!s.ok()) {
    std::fprintf(stderr, "instructor_bench: %s\n", s.status().ToString().c_str());
    return 1;
  }
  auto ins = demian::learned_instructor::LearnedInstructor::Load(o.out, {threads});
  if (!ins.ok()) {
    std::fprintf(stderr, "instructor_bench: %s\n", ins.status().ToString().c_str());
    return 1;
  }
  std::vector<double> direct, http;
  double tokens = 0;
  for (int i = 0; i < requests; ++i) {
    const int t = i % tasks;
    std::vector<Image> frames = {Frame(t, 0, 0), Frame(t, 0, 1), Frame(t, 0, 2)};
    auto a = Clock::now();
    auto g = (*ins)->Answer(Task(t), frames);
    direct.push_back(std::chrono::duration<double, std::milli>(Clock::now() - a).count());
    if (g.ok()) tokens += g->completion_tokens;
  }
  demian::learned_instructor::InstructorServerOptions so;
  so.port = 0;
  auto server = demian::learned_instructor::InstructorServer::Start(**ins, so);
  if (!server.ok()) return 1;
  const std::string url = "http://127.0.0.1:" + std::to_string((*server)->port()) + "/v1/chat/completions";
  CURL* curl = curl_easy_init();
  for (int i = 0; i < requests; ++i) {
    const int t = i % tasks;
    nlohmann::json content = nlohmann::json::array();
    for (int k = 0; k < 3; ++k)
      content.push_back({{"type", "image_url"},
                         {"image_url",
                          {{"url", "data:image/jpeg;base64," +
                                       demian::Base64Encode(*demian::video::EncodeJpeg(Frame(t, 0, k), 90))}}}});
    content.push_back({{"type", "text"}, {"text", Task(t)}});
    const std::string body =
        nlohmann::json{{"model", "m"}, {"messages", {{{"role", "user"}, {"content", content}}}}}.dump();
    std::string reply;
    curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
    curl_easy_setopt(curl, CURLOPT_POSTFIELDS, body.c_str());
    curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, Append);
    curl_easy_setopt(curl, CURLOPT_WRITEDATA, &reply);
    auto a = Clock::now();
    curl_easy_perform(curl);
    http.push_back(std::chrono::duration<double, std::milli>(Clock::now() - a).count());
  }
  curl_easy_cleanup(curl);
  nlohmann::json j = {{"steps", s->steps},
                      {"train_seconds", s->seconds},
                      {"steps_per_s", s->seconds > 0 ? s->steps / s->seconds : 0},
                      {"parameters", s->parameters},
                      {"first_loss", s->first_loss},
                      {"last_loss", s->last_loss},
                      {"threads", threads},
                      {"mean_completion_tokens", requests > 0 ? tokens / requests : 0},
                      {"answer_ms", {{"p50", Pct(direct, 0.5)}, {"p99", Pct(direct, 0.99)}}},
                      {"http_answer_ms", {{"p50", Pct(http, 0.5)}, {"p99", Pct(http, 0.99)}}}};
  std::puts(j.dump().c_str());
  return 0;
}
