// annotate_bench — client-side cost of the openai backend.
//
// Starts tools/fake_vlm_server answering at once, then for each --concurrency level submits
// --calls per-aspect requests (four aspect calls per segment sharing two small JPEG frames, as
// the job runner does) and reports:
//   calls/s            wall-clock throughput of the backend against a server that costs ~nothing
//   client CPU/call    user+sys CPU of this process (the caller thread building prompts + the
//                      curl I/O thread) divided by calls; the fake server is another process
//   server max in-flight  the fake server's observed maximum of concurrent requests (GET /stats)
// Output: a table on stdout and one JSON line per level (prefix "json: ").
//
// The full-job part (peak RSS of `demian annotate` over a 10x larger dataset staying flat)
// needs the job runner (src/annotate/); see FullJobRss() below for the hook.
//
// Usage: annotate_bench [--calls 4000] [--concurrency 1,8,64] [--server PATH] [--server-threads 1]
#include <curl/curl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <turbojpeg.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "backend/openai.h"
#include "common/log.h"

namespace {

using nlohmann::json;

struct Server {
  pid_t pid = -1;
  int port = 0;
  ~Server() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
  }
};

bool StartServer(Server& s, const std::string& path, int threads) {
  int out[2];
  if (pipe(out) != 0) return false;
  std::vector<std::string> argv = {path, "--port", "0", "--threads", std::to_string(threads)};
  s.pid = fork();
  if (s.pid == 0) {
    dup2(out[1], 1);
    close(out[0]);
    close(out[1]);
    std::vector<char*> c;
    for (auto& a : argv) c.push_back(a.data());
    c.push_back(nullptr);
    execv(c[0], c.data());
    _exit(127);
  }
  close(out[1]);
  std::string line;
  char ch;
  while (read(out[0], &ch, 1) == 1 && ch != '\n') line += ch;
  close(out[0]);
  s.port = std::atoi(line.c_str());
  return s.port > 0;
}

json GetStats(int port) {
  std::string body;
  CURL* c = curl_easy_init();
  std::string url = "http://127.0.0.1:" + std::to_string(port) + "/stats";
  curl_easy_setopt(c, CURLOPT_URL, url.c_str());
  curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, +[](char* d, size_t sz, size_t n, void* u) {
    static_cast<std::string*>(u)->append(d, sz * n);
    return sz * n;
  });
  curl_easy_setopt(c, CURLOPT_WRITEDATA, &body);
  curl_easy_perform(c);
  curl_easy_cleanup(c);
  return json::parse(body, nullptr, false);
}

std::string Jpeg(int w, int h, int shade) {
  std::vector<unsigned char> rgb(static_cast<size_t>(w) * h * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<unsigned char>((i * 13 + shade) & 0xFF);
  tjhandle tj = tjInitCompress();
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  tjCompress2(tj, rgb.data(), w, 0, h, TJPF_RGB, &buf, &size, TJSAMP_420, 85, 0);
  std::string out(reinterpret_cast<char*>(buf), size);
  tjFree(buf);
  tjDestroy(tj);
  return out;
}

double CpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
}

// Hook for the job-level measurement: peak RSS of `demian annotate --backend openai` over the
// sample dataset and a 10x larger one, against this fake server. Needs src/annotate/ (the job
// runner); until it lands this reports that it was skipped.
void FullJobRss() {
  std::cout << "full-job RSS: skipped (needs the annotate job runner; run `demian annotate --backend openai "
               "--endpoint <fake server>` under /usr/bin/time -v on 1x and 10x datasets)\n";
}

}  // namespace

int main(int argc, char** argv) {
  int calls = 4000;
  std::string levels = "1,8,64";
  std::string server_path = (std::filesystem::path(argv[0]).parent_path() / "fake_vlm_server").string();
  int server_threads = 1;
  int frame_px = 256;
  CLI::App app{"openai backend client-side benchmark against tools/fake_vlm_server"};
  app.add_option("--calls", calls, "calls per concurrency level");
  app.add_option("--concurrency", levels, "comma-separated levels");
  app.add_option("--server", server_path, "fake_vlm_server binary");
  app.add_option("--server-threads", server_threads, "fake server I/O threads");
  app.add_option("--frame-px", frame_px, "frame width and height (two frames per segment)");
  CLI11_PARSE(app, argc, argv);
  spdlog::set_level(spdlog::level::warn);

  std::vector<int> conc;
  std::stringstream ss(levels);
  for (std::string t; std::getline(ss, t, ',');) conc.push_back(std::atoi(t.c_str()));

  auto frames = std::make_shared<std::vector<std::string>>(
      std::vector<std::string>{Jpeg(frame_px, frame_px, 1), Jpeg(frame_px, frame_px, 77)});
  demian::segment::Segment seg;
  std::printf("%-12s %10s %16s %20s %10s\n", "concurrency", "calls/s", "client CPU/call", "server max in-flight", "failed");
  for (int c : conc) {
    Server server;
    if (!StartServer(server, server_path, server_threads)) {
      std::cerr << "annotate_bench: could not start " << server_path << "\n";
      return 1;
    }
    demian::backend::OpenAiOptions o;
    o.endpoints = {"http://127.0.0.1:" + std::to_string(server.port) + "/v1"};
    o.model = "bench";
    o.concurrency = c;
    o.api_key_env = "DEMIAN_BENCH_NO_KEY";
    auto made = demian::backend::MakeOpenAiBackend(o);
    if (!made.ok()) {
      std::cerr << made.status().ToString() << "\n";
      return 1;
    }
    auto backend = std::move(made).value();
    std::atomic<int> failed{0};
    double cpu0 = CpuSeconds();
    auto t0 = std::chrono::steady_clock::now();
    std::shared_ptr<std::vector<std::string>> seg_frames;
    for (int i = 0; i < calls; ++i) {
      const auto& aspect = demian::backend::AllAspects()[i % 4];
      // A new frame vector per segment (every 4 calls), as the job runner would hand over.
      if (i % 4 == 0) seg_frames = std::make_shared<std::vector<std::string>>(*frames);
      demian::backend::AnnotationRequest r;
      r.segment = &seg;
      r.aspects = {aspect};
      r.system_text = "You annotate robot demonstrations.";
      r.frames_jpeg = seg_frames;
      r.context_text = "Task: pick up the cube. Segment " + std::to_string(i / 4) + ".";
      r.instructions[aspect] = "Describe the " + aspect + ".";
      backend->Submit(std::move(r), [&failed, aspect](demian::backend::AnnotationReply reply) {
        if (reply.results[aspect].status != demian::backend::AnnotationStatus::kOk) failed++;
      });
    }
    backend->Drain();
    double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double cpu = CpuSeconds() - cpu0;
    json st = GetStats(server.port);
    int max_in_flight = st.is_object() ? st.value("max_in_flight", -1) : -1;
    std::printf("%-12d %10.0f %13.1f us %20d %10d\n", c, calls / wall, cpu / calls * 1e6, max_in_flight, failed.load());
    json line = {{"concurrency", c}, {"calls", calls}, {"calls_per_s", calls / wall},
                 {"client_cpu_us_per_call", cpu / calls * 1e6}, {"server_max_in_flight", max_in_flight},
                 {"failed", failed.load()}, {"frame_px", frame_px}};
    std::cout << "json: " << line.dump() << std::endl;
  }
  FullJobRss();
  return 0;
}
