// Embedded instructor latency per answer on synthetic indexes of 10K segments:
//   one_task    all 10K segments belong to the queried task (the worst case for retrieval)
//   100_tasks   100 tasks x 100 segments; a known task
//   unseen      the same index; a task description not in the reward table (TF-IDF step too)
//   embed       EmbedFrames of three 256x256 frames (what Ask adds on top of AskEmbedded)
//   one_100k    (--big) 100K segments of one task
// Target: p99 <= 1 ms per answer. Run: build/instruct_bench [--answers N] [--big]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "instruct/instructor.h"

using namespace demian;

namespace {

std::vector<float> RandomEmbedding(std::mt19937_64& rng) {
  std::normal_distribution<float> n;
  std::vector<float> v(instruct::kEmbeddingDim);
  double norm = 0;
  for (auto& x : v) {
    x = n(rng);
    norm += x * x;
  }
  for (auto& x : v) x /= static_cast<float>(std::sqrt(norm));
  return v;
}

results::TaskRewards Row(const std::string& task, std::mt19937_64& rng) {
  results::TaskRewards t;
  t.task = task;
  t.baseline = results::Ratio(40, 100);
  for (const auto& a : results::kAspects) t.aspects[std::string(a)] = results::Ratio(40 + rng() % 20, 100);
  return t;
}

const char* kWords[] = {"pick", "place", "open", "close", "drawer", "cabinet", "cube", "bowl", "mug", "sink",
                        "turn", "on", "off", "microwave", "door", "left", "right", "counter", "stove", "button"};

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

double Pct(const std::vector<double>& sorted, int p) {
  return sorted[std::min(sorted.size() - 1, sorted.size() * static_cast<size_t>(p) / 100)];
}

// Wall time and this thread's CPU time per answer: on a shared machine the wall p99 measures
// preemption by other processes; the CPU p99 is what the answer itself costs.
template <typename F>
void Measure(const char* name, int answers, F&& fn) {
  std::vector<double> ms, cpu;
  for (int i = 0; i < answers; ++i) {
    double c0 = ThreadCpuMs();
    auto t0 = std::chrono::steady_clock::now();
    fn(i);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    cpu.push_back(ThreadCpuMs() - c0);
  }
  std::sort(ms.begin(), ms.end());
  std::sort(cpu.begin(), cpu.end());
  double sum = 0;
  for (double x : ms) sum += x;
  std::printf("%-10s answers %6d  wall mean %.4f p50 %.4f p99 %.4f ms  cpu p50 %.4f p99 %.4f ms\n", name, answers,
              sum / ms.size(), Pct(ms, 50), Pct(ms, 99), Pct(cpu, 50), Pct(cpu, 99));
}

}  // namespace

int main(int argc, char** argv) {
  int answers = 2000;
  bool big = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--big")) big = true;
    if (i + 1 < argc && !std::strcmp(argv[i], "--answers")) answers = std::max(1, std::atoi(argv[i + 1]));
  }
  std::mt19937_64 rng(1);
  std::map<std::string, std::string> caps;
  for (const auto& a : results::kAspects) caps[std::string(a)] = "The gripper moves left and closes on the object.";

  // one task, 10K segments
  std::vector<instruct::IndexEntry> one;
  for (int i = 0; i < 10000; ++i) one.push_back({"open the drawer", i, "s" + std::to_string(i), caps, RandomEmbedding(rng)});
  results::RewardTable t1;
  t1.tasks.push_back(Row("open the drawer", rng));
  auto ins1 = instruct::EmbeddedInstructor::FromEntries(std::move(one), t1, {});
  if (!ins1.ok()) return std::fprintf(stderr, "%s\n", ins1.status().ToString().c_str()), 1;
  std::vector<std::vector<float>> queries;
  for (int i = 0; i < 64; ++i) queries.push_back(RandomEmbedding(rng));
  Measure("one_task", answers, [&](int i) { (void)ins1->AskEmbedded("open the drawer", queries[i % 64]); });
  if (big) {  // --big: 100K segments of one task
    std::vector<instruct::IndexEntry> hundred;
    for (int i = 0; i < 100000; ++i)
      hundred.push_back({"open the drawer", i, "s" + std::to_string(i), caps, RandomEmbedding(rng)});
    auto ins100 = instruct::EmbeddedInstructor::FromEntries(std::move(hundred), t1, {});
    if (!ins100.ok()) return std::fprintf(stderr, "%s\n", ins100.status().ToString().c_str()), 1;
    Measure("one_100k", std::max(1, answers / 10),
            [&](int i) { (void)ins100->AskEmbedded("open the drawer", queries[i % 64]); });
  }

  // 100 tasks x 100 segments
  std::vector<instruct::IndexEntry> many;
  results::RewardTable t2;
  std::vector<std::string> names;
  for (int k = 0; k < 100; ++k) {
    std::string name = std::string(kWords[rng() % 20]) + " the " + kWords[rng() % 20] + " " + kWords[rng() % 20] +
                       " " + std::to_string(k);
    names.push_back(name);
    t2.tasks.push_back(Row(name, rng));
    for (int i = 0; i < 100; ++i) many.push_back({name, k * 100 + i, "s", caps, RandomEmbedding(rng)});
  }
  auto ins2 = instruct::EmbeddedInstructor::FromEntries(std::move(many), t2, {});
  if (!ins2.ok()) return std::fprintf(stderr, "%s\n", ins2.status().ToString().c_str()), 1;
  Measure("100_tasks", answers, [&](int i) { (void)ins2->AskEmbedded(names[i % 100], queries[i % 64]); });
  Measure("unseen", answers, [&](int i) {
    (void)ins2->AskEmbedded(std::string("please ") + kWords[i % 20] + " the " + kWords[(i * 7) % 20] + " now",
                            queries[i % 64]);
  });
  std::vector<Image> frames(3);
  for (auto& f : frames) {
    f.width = f.height = 256;
    f.rgb.resize(256 * 256 * 3);
    for (auto& b : f.rgb) b = static_cast<uint8_t>(rng());
  }
  Measure("embed", answers, [&](int) { (void)instruct::EmbedFrames(frames); });
  return 0;
}
