// Tests of the instruct module: target distributions and their sampling statistics, task
// matching, the embedded instructor, and black-box runs of `demian sft`, `demian mix` and
// `demian instruct` on a `demian sample` dataset annotated with the kinematic backend.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include <nlohmann/json.hpp>

#include "dataset/dataset.h"
#include "instruct/corpus.h"
#include "instruct/embedding_cache.h"
#include "instruct/instructor.h"
#include "instruct/mix.h"
#include "instruct/sft.h"
#include "instruct/targets.h"
#include "results/rewards.h"
#include "sql/duck.h"
#include "testing/testing.h"

namespace demian::instruct {
namespace {
namespace instruct_test {

using testing::RunDemian;
namespace fs = std::filesystem;

results::TaskRewards Row(const std::string& task, double base, std::vector<double> w) {
  results::TaskRewards t;
  t.task = task;
  t.baseline = results::Ratio::FromDouble(base);
  bool all_below = true;
  for (int i = 0; i < 4; ++i) {
    t.aspects[std::string(results::kAspects[i])] = results::Ratio::FromDouble(w[i]);
    if (!(w[i] < base)) all_below = false;
  }
  t.abstain = all_below;
  return t;
}

// Pearson chi-square of counts against probabilities.
double ChiSquare(const std::map<std::string, int>& counts, const TargetDistribution& d, int n) {
  double chi = 0;
  for (const auto& a : d.aspects) {
    double e = a.probability * n;
    double o = counts.count(a.aspect) ? counts.at(a.aspect) : 0;
    chi += (o - e) * (o - e) / e;
  }
  return chi;
}

TEST(Targets, SoftmaxOverTopKInPercent) {
  auto row = Row("t", 0.40, {0.46, 0.50, 0.44, 0.52});
  TargetOptions o;  // T = 2, k = 3, percent
  auto d = Distribution(row, o);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  ASSERT_EQ(d->aspects.size(), 3u);
  EXPECT_EQ(d->aspects[0].aspect, "reasoning");
  EXPECT_EQ(d->aspects[1].aspect, "scene_composition");
  EXPECT_EQ(d->aspects[2].aspect, "physical_motion");  // arm_pose (44) cut
  double z = std::exp(52 / 2.0) + std::exp(50 / 2.0) + std::exp(46 / 2.0);
  EXPECT_NEAR(d->aspects[0].probability, std::exp(52 / 2.0) / z, 1e-12);
  EXPECT_NEAR(d->aspects[2].probability, std::exp(46 / 2.0) / z, 1e-12);
  // Fractions: the same rewards are nearly uniform at T = 2.
  o.units = RewardUnits::kFraction;
  auto f = Distribution(row, o);
  ASSERT_TRUE(f.ok());
  EXPECT_LT(f->aspects[0].probability - f->aspects[2].probability, 0.02);
}

TEST(Targets, TemperatureSharpensOrFlattens) {
  auto row = Row("t", 0.40, {0.46, 0.50, 0.44, 0.52});
  TargetOptions cold, hot;
  cold.temperature = 0.5;
  hot.temperature = 20;
  auto c = Distribution(row, cold), h = Distribution(row, hot);
  ASSERT_TRUE(c.ok() && h.ok());
  EXPECT_GT(c->aspects[0].probability, 0.97);
  EXPECT_LT(h->aspects[0].probability, 0.45);
  EXPECT_GT(h->aspects[0].probability, h->aspects[2].probability);
}

TEST(Targets, Top1AbstainTiesAndBadOptions) {
  auto row = Row("t", 0.40, {0.46, 0.50, 0.50, 0.52});
  TargetOptions o;
  o.top1 = true;
  auto d = Distribution(row, o);
  ASSERT_TRUE(d.ok());
  ASSERT_EQ(d->aspects.size(), 1u);
  EXPECT_EQ(d->aspects[0].aspect, "reasoning");
  EXPECT_EQ(d->aspects[0].probability, 1.0);
  o.top1 = false;
  o.top_k = 2;  // scene_composition and arm_pose tie at the cut: canonical order keeps scene
  auto t = Distribution(row, o);
  ASSERT_TRUE(t.ok());
  EXPECT_TRUE(t->tie_at_cut);
  EXPECT_EQ(t->aspects[1].aspect, "scene_composition");
  auto ab = Distribution(Row("a", 0.6, {0.5, 0.4, 0.55, 0.3}), TargetOptions{});
  ASSERT_TRUE(ab.ok());
  EXPECT_TRUE(ab->abstain);
  EXPECT_TRUE(ab->aspects.empty());
  TargetOptions bad;
  bad.temperature = 0;
  EXPECT_FALSE(Distribution(row, bad).ok());
  bad.temperature = 2;
  bad.top_k = 5;
  EXPECT_FALSE(Distribution(row, bad).ok());
}

// The empirical frequencies of the sampler match the softmax: chi-square with k-1 = 2 degrees
// of freedom below the p = 0.001 critical value (13.82), for several temperatures, and the
// truncated aspect is never drawn.
TEST(Targets, SampledFrequenciesMatchTheSoftmax) {
  auto row = Row("t", 0.40, {0.46, 0.50, 0.44, 0.52});
  for (double temp : {1.0, 2.0, 4.0, 10.0}) {
    TargetOptions o;
    o.temperature = temp;
    auto d = Distribution(row, o);
    ASSERT_TRUE(d.ok());
    std::mt19937_64 rng(1234);
    std::map<std::string, int> counts;
    const int n = 20000;
    for (int i = 0; i < n; ++i) counts[SampleAspect(*d, rng)]++;
    EXPECT_EQ(counts.count("arm_pose"), 0u) << "top-k truncation violated at T=" << temp;
    EXPECT_LT(ChiSquare(counts, *d, n), 13.82) << "T=" << temp;
  }
  // Same seed, same sequence.
  TargetOptions o;
  auto d = Distribution(row, o);
  std::mt19937_64 a(7), b(7);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(SampleAspect(*d, a), SampleAspect(*d, b));
}

TEST(Targets, TaskMatcherExactFoldedAndMap) {
  results::RewardTable table;
  table.tasks = {Row("PickCube", 0.4, {.5, .5, .5, .5}), Row("open the drawer", 0.4, {.5, .5, .5, .5})};
  testing::TempDir dir("match");
  auto m = TaskMatcher::Make(table, "");
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->Match("open the drawer")->task, "open the drawer");
  EXPECT_EQ(m->Match("  Open  the DRAWER ")->task, "open the drawer");
  EXPECT_EQ(m->Match("pick up the cube"), nullptr);
  testing::WriteFile(dir / "map.json", R"({"PickCube": "pick up the cube"})");
  auto mm = TaskMatcher::Make(table, dir / "map.json");
  ASSERT_TRUE(mm.ok()) << mm.status().ToString();
  EXPECT_EQ(mm->Match("Pick up the cube")->task, "PickCube");
  testing::WriteFile(dir / "bad.json", R"({"Nope": "x"})");
  EXPECT_FALSE(TaskMatcher::Make(table, dir / "bad.json").ok());
  testing::WriteFile(dir / "bad2.json", "[1,2]");
  EXPECT_FALSE(TaskMatcher::Make(table, dir / "bad2.json").ok());
}

Image Solid(int w, int h, uint8_t r, uint8_t g, uint8_t b, bool left_bright = false) {
  Image im{w, h, std::vector<uint8_t>(static_cast<size_t>(w) * h * 3)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t* p = im.rgb.data() + (static_cast<size_t>(y) * w + x) * 3;
      uint8_t k = left_bright && x < w / 2 ? 200 : 0;
      p[0] = static_cast<uint8_t>(std::min(255, r + k));
      p[1] = g;
      p[2] = b;
    }
  return im;
}

TEST(Embedding, CosineOfThumbnails) {
  auto a = EmbedFrames({Solid(64, 48, 10, 200, 30, true)});
  auto a2 = EmbedFrames({Solid(32, 24, 10, 200, 30, true)});  // same picture, other size
  auto b = EmbedFrames({Solid(64, 48, 200, 10, 30)});
  ASSERT_EQ(a.size(), static_cast<size_t>(kEmbeddingDim));
  auto dot = [](const std::vector<float>& x, const std::vector<float>& y) {
    double s = 0;
    for (size_t i = 0; i < x.size(); ++i) s += x[i] * y[i];
    return s;
  };
  EXPECT_NEAR(dot(a, a), 1.0, 1e-5);
  EXPECT_NEAR(dot(a, a2), 1.0, 1e-3);
  EXPECT_LT(dot(a, b), 0.9);
  EXPECT_TRUE(EmbedFrames({}).empty());
  Image lying{64, 64, std::vector<uint8_t>(10)};  // claims more pixels than it has
  EXPECT_EQ(EmbedFrames({lying}).size(), static_cast<size_t>(kEmbeddingDim));
  auto tiny = EmbedFrames({Solid(3, 2, 1, 2, 3)});  // smaller than the thumbnail: no crash
  EXPECT_EQ(tiny.size(), static_cast<size_t>(kEmbeddingDim));
}

results::RewardTable ToyTable() {
  results::RewardTable table;
  table.tasks = {Row("open the drawer", 0.40, {0.46, 0.50, 0.44, 0.52}),
                 Row("press the red button", 0.60, {0.50, 0.40, 0.55, 0.30})};
  for (auto& t : table.tasks) {
    if (t.abstain) {
      t.oracle = {"baseline"};
      table.abstain.push_back(t.task);
    } else {
      t.oracle = BestAspects(t);
    }
  }
  return table;
}

std::vector<IndexEntry> ToyEntries() {
  std::vector<IndexEntry> e;
  auto caps = [](const std::string& tag) {
    std::map<std::string, std::string> c;
    for (const auto& a : results::kAspects) c[std::string(a)] = std::string(a) + " of " + tag + ".";
    return c;
  };
  e.push_back({"open the drawer", 0, "s0", caps("green drawer"), EmbedFrames({Solid(32, 32, 10, 200, 30)})});
  e.push_back({"open the drawer", 1, "s1", caps("red drawer"), EmbedFrames({Solid(32, 32, 200, 10, 30, true)})});
  e.push_back({"press the red button", 2, "s2", caps("button"), EmbedFrames({Solid(32, 32, 0, 0, 200)})});
  return e;
}

TEST(EmbeddedInstructor, KnownUnseenAbstainAndImages) {
  auto ins = EmbeddedInstructor::FromEntries(ToyEntries(), ToyTable(), {});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  auto a = ins->Ask("Open the drawer", {Solid(40, 40, 200, 10, 30, true)});
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(a->text);
  EXPECT_EQ(a->aspect, "reasoning");  // argmax w
  EXPECT_EQ(*a->text, "reasoning of red drawer.");  // nearest frames
  EXPECT_NE(a->reason.find("reward table"), std::string::npos) << a->reason;
  auto g = ins->Ask("open the drawer", {Solid(40, 40, 10, 200, 30)});
  ASSERT_TRUE(g.ok() && g->text);
  EXPECT_EQ(*g->text, "reasoning of green drawer.");
  // Unseen task resolves by text to the drawer task.
  auto u = ins->Ask("open the top drawer slowly", {});
  ASSERT_TRUE(u.ok());
  EXPECT_EQ(u->reward_task, "open the drawer");
  EXPECT_GT(u->task_similarity, 0.2);
  EXPECT_NE(u->reason.find("unseen task"), std::string::npos);
  // Abstain task says nothing.
  auto b = ins->Ask("press the red button", {Solid(8, 8, 0, 0, 200)});
  ASSERT_TRUE(b.ok());
  EXPECT_FALSE(b->text);
  EXPECT_NE(b->reason.find("abstain"), std::string::npos);
  // Nothing in common: abstain, not a crash.
  auto n = ins->Ask("juggle", {});
  ASSERT_TRUE(n.ok());
  EXPECT_FALSE(n->text);
  EXPECT_FALSE(ins->Ask("", {}).ok());
  Image broken{10, 10, std::vector<uint8_t>(7)};
  EXPECT_FALSE(ins->Ask("open the drawer", {broken}).ok());
  // Fixed aspect: the store caption of that aspect regardless of rewards (even on abstain tasks).
  auto f = ins->AskFixed("press the red button", {}, "arm_pose");
  ASSERT_TRUE(f.ok() && f->text);
  EXPECT_EQ(*f->text, "arm_pose of button.");
  EXPECT_FALSE(ins->AskFixed("open the drawer", {}, "nonsense").ok());
}

// dynamic-instructor asks per phase of a composite task: the phase's atomic task comes from the
// indexed tasks' descriptions found in the composite text, in their order there.
TEST(EmbeddedInstructor, PhaseTaskDecomposesACompositeByTheKnownTasks) {
  auto entries = ToyEntries();
  entries.push_back({"open the drawer slowly", 3, "s3", {}, {}});
  auto ins = EmbeddedInstructor::FromEntries(entries, results::RewardTable{}, {});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  const std::string c = "Open the Drawer, then press the red button";
  EXPECT_EQ(ins->PhaseTask(c, 0, 2).value_or("-"), "open the drawer");  // the dataset's spelling
  EXPECT_EQ(ins->PhaseTask(c, 1, 2).value_or("-"), "press the red button");
  EXPECT_EQ(ins->PhaseTask("press the red button, then open the drawer", 0, 2).value_or("-"), "press the red button");
  // The longest of two overlapping descriptions; a description repeated is two phases.
  EXPECT_EQ(ins->PhaseTask("open the drawer slowly, then press the red button", 0, 2).value_or("-"),
            "open the drawer slowly");
  EXPECT_EQ(ins->PhaseTask("open the drawer, press the red button, open the drawer", 2, 3).value_or("-"),
            "open the drawer");
  // Not exactly phase_count known tasks, a phase out of range, a match inside a word: nullopt.
  EXPECT_FALSE(ins->PhaseTask(c, 0, 3));
  EXPECT_FALSE(ins->PhaseTask(c, 2, 2));
  EXPECT_FALSE(ins->PhaseTask(c, -1, 2));
  EXPECT_FALSE(ins->PhaseTask("reopen the drawers, then press the red button", 0, 2));
  EXPECT_FALSE(ins->PhaseTask("juggle, then juggle again", 0, 2));
}

// The scan screens rows with int8 copies; the answer must be the one an exact float scan gives,
// including near-ties (rows that differ from the best by less than the quantisation error).
TEST(EmbeddedInstructor, NearestIsTheExactArgmaxOverTheTask) {
  std::mt19937_64 rng(7);
  std::normal_distribution<float> n;
  auto unit = [&](std::vector<float> v) {
    double norm = 0;
    for (float x : v) norm += static_cast<double>(x) * x;
    for (auto& x : v) x = static_cast<float>(x / std::sqrt(norm));
    return v;
  };
  std::map<std::string, std::string> caps;
  for (const auto& a : results::kAspects) caps[std::string(a)] = "caption";
  std::vector<IndexEntry> entries;
  std::vector<std::vector<float>> vecs;
  for (int i = 0; i < 600; ++i) {
    std::vector<float> v(kEmbeddingDim);
    for (auto& x : v) x = n(rng);
    if (i % 3 == 1) {  // a near-twin of the previous row
      v = vecs.back();
      v[static_cast<size_t>(i) % kEmbeddingDim] += 1e-3f;
    }
    vecs.push_back(unit(v));
    entries.push_back({"open the drawer", i, "s" + std::to_string(i), caps, vecs.back()});
  }
  entries.push_back({"open the drawer", 600, "empty", caps, {}});  // no embedding: similarity 0
  results::RewardTable table;
  table.tasks.push_back(Row("open the drawer", 0.4, {0.5, 0.6, 0.7, 0.8}));
  auto ins = EmbeddedInstructor::FromEntries(entries, table, {});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  for (int q = 0; q < 40; ++q) {
    std::vector<float> query = q % 2 ? vecs[static_cast<size_t>(q * 13) % vecs.size()] : std::vector<float>();
    if (query.empty()) {
      query.resize(kEmbeddingDim);
      for (auto& x : query) x = n(rng);
      query = unit(query);
    }
    int64_t skip = q % 4 == 1 ? static_cast<int64_t>(q * 13) % 600 : -1;  // leave-one-episode-out
    long best = -1;
    float best_sim = -2;
    for (size_t i = 0; i < vecs.size(); ++i) {
      if (static_cast<int64_t>(i) == skip) continue;
      float s8[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      for (int k = 0; k < kEmbeddingDim; k += 8)
        for (int j = 0; j < 8; ++j) s8[j] += query[k + j] * vecs[i][k + j];
      float s = ((s8[0] + s8[1]) + (s8[2] + s8[3])) + ((s8[4] + s8[5]) + (s8[6] + s8[7]));
      if (s > best_sim) {
        best_sim = s;
        best = static_cast<long>(i);
      }
    }
    auto a = ins->AskEmbedded("open the drawer", query, {skip, false});
    ASSERT_TRUE(a.ok() && a->text) << q;
    EXPECT_EQ(a->segment_id, "s" + std::to_string(best)) << "query " << q;
    EXPECT_FLOAT_EQ(static_cast<float>(a->image_similarity), best_sim) << "query " << q;
  }
}

// fixed:ASPECT and random run without a reward table: a reworded task still finds the store's
// nearest task by text, and a task sharing no word finds nothing (no injection, no error).
TEST(EmbeddedInstructor, FixedWithoutRewardsResolvesRewordedTasks) {
  auto ins = EmbeddedInstructor::FromEntries(ToyEntries(), results::RewardTable{}, {});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  auto exact = ins->AskFixed("Press the red  button", {}, "physical_motion");
  ASSERT_TRUE(exact.ok() && exact->text);
  EXPECT_EQ(*exact->text, "physical_motion of button.");
  auto reworded = ins->AskFixed("please press the button", {}, "physical_motion");
  ASSERT_TRUE(reworded.ok() && reworded->text) << (reworded.ok() ? reworded->reason : reworded.status().ToString());
  EXPECT_EQ(*reworded->text, "physical_motion of button.");
  EXPECT_NE(reworded->reason.find("press the red button"), std::string::npos) << reworded->reason;
  EXPECT_GT(reworded->task_similarity, 0.2);
  auto drawer = ins->AskFixed("open drawer", {Solid(40, 40, 10, 200, 30)}, "reasoning");
  ASSERT_TRUE(drawer.ok() && drawer->text);
  EXPECT_EQ(*drawer->text, "reasoning of green drawer.");  // then the nearest frames
  auto none = ins->AskFixed("juggle", {}, "reasoning");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->text);
}

TEST(EmbeddedInstructor, SampledChoiceIsSeededPerTask) {
  InstructorOptions o;
  o.sample = true;
  o.target.temperature = 100;  // near uniform over the top 3
  std::set<std::string> seen;
  for (uint64_t seed = 0; seed < 40; ++seed) {
    o.seed = seed;
    auto ins = EmbeddedInstructor::FromEntries(ToyEntries(), ToyTable(), o);
    ASSERT_TRUE(ins.ok());
    auto a1 = ins->Ask("open the drawer", {}), a2 = ins->Ask("open the drawer", {});
    ASSERT_TRUE(a1.ok() && a2.ok());
    EXPECT_EQ(a1->aspect, a2->aspect);
    seen.insert(a1->aspect);
  }
  EXPECT_EQ(seen, (std::set<std::string>{"reasoning", "scene_composition", "physical_motion"}));
}

TEST(EmbeddedInstructor, EvaluateLeaveOneEpisodeOut) {
  auto ins = EmbeddedInstructor::FromEntries(ToyEntries(), ToyTable(), {});
  ASSERT_TRUE(ins.ok());
  auto r = Evaluate(*ins);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->queries, 3);
  EXPECT_EQ(r->oracle_agree, 3);
  EXPECT_EQ(r->abstained, 1);
  EXPECT_EQ(r->abstained_correctly, 1);
  EXPECT_GE(r->latency_p99_ms, r->latency_p50_ms);
  auto j = r->ToJson();
  EXPECT_EQ(j["abstain_precision"], 1.0);
}

TEST(EmbeddingCache, RoundTripAndRejectsWhatItCannotTrust) {
  testing::TempDir dir("embcache");
  const std::string path = dir / "c.embeddings";
  EXPECT_TRUE(LoadEmbeddingCache(path, 4)->empty());  // absent: empty, not an error
  EmbeddingMap m = {{"seg-a", {1, 2, 3, 4}}, {"seg-b", {-1, 0.5f, 0, 9}}, {"wrong-size", {1}}};
  ASSERT_TRUE(SaveEmbeddingCache(path, 4, m).ok());
  auto back = LoadEmbeddingCache(path, 4);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->size(), 2u);
  EXPECT_EQ(back->at("seg-b"), (std::vector<float>{-1, 0.5f, 0, 9}));
  EXPECT_EQ(LoadEmbeddingCache(path, 8).status().code(), StatusCode::kCorrupt);  // another width
  std::string bytes = testing::ReadFile(path);
  testing::WriteFile(path, bytes.substr(0, bytes.size() - 3));
  EXPECT_EQ(LoadEmbeddingCache(path, 4).status().code(), StatusCode::kCorrupt);  // truncated
  std::string huge = bytes;
  huge[16] = '\xff';  // count byte: more entries than the file can hold
  testing::WriteFile(path, huge);
  EXPECT_EQ(LoadEmbeddingCache(path, 4).status().code(), StatusCode::kCorrupt);
  testing::WriteFile(path, "not a cache at all");
  EXPECT_EQ(LoadEmbeddingCache(path, 4).status().code(), StatusCode::kCorrupt);
}

// --- black-box: a sample dataset annotated with the kinematic backend ------------------------

class Pipeline : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir("instruct");
    // Three tasks, two episodes each: every query has an episode of its own task to retrieve.
    std::string error;
    ds_ = new std::string(demian::testing::SampleDataset(
        {"--size", "64x48", "--episodes", "6", "--tasks", "pick_red_green,open_drawer,press_button"}, "ds", &error));
    ASSERT_FALSE(ds_->empty()) << error;
    auto a = RunDemian({"annotate", *ds_, "--store", *dir_ / "st.duckdb", "--strategy", "gripper"});
    ASSERT_EQ(a.exit_code, 0) << a.err;
    auto ds = dataset::Dataset::Open(*ds_);
    ASSERT_TRUE(ds.ok());
    std::set<std::string> tasks;
    for (const auto& e : (*ds)->episodes()) tasks.insert(e.task);
    ASSERT_GE(tasks.size(), 3u);
    tasks_ = new std::vector<std::string>(tasks.begin(), tasks.end());
    // Task 0 prefers reasoning, task 1 abstains, task 2 is named in upper case (folded match).
    std::string csv = "task,condition,sr\n";
    auto add = [&](const std::string& t, std::vector<double> v) {
      const char* conds[] = {"baseline", "physical_motion", "scene_composition", "arm_pose", "reasoning"};
      for (int i = 0; i < 5; ++i) csv += "\"" + t + "\"," + conds[i] + "," + std::to_string(v[i]) + "\n";
    };
    add((*tasks_)[0], {0.40, 0.46, 0.50, 0.44, 0.52});
    add((*tasks_)[1], {0.60, 0.50, 0.40, 0.55, 0.30});
    std::string upper = (*tasks_)[2];
    for (auto& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    add(upper, {0.30, 0.60, 0.35, 0.31, 0.32});
    testing::WriteFile(*dir_ / "results.csv", csv);
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete tasks_;
  }
  static testing::TempDir* dir_;
  static std::string* ds_;  // the shared sample dataset (read-only)
  static std::vector<std::string>* tasks_;
};
testing::TempDir* Pipeline::dir_ = nullptr;
std::string* Pipeline::ds_ = nullptr;
std::vector<std::string>* Pipeline::tasks_ = nullptr;

std::vector<nlohmann::json> ReadJsonl(const std::string& path) {
  std::vector<nlohmann::json> rows;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) rows.push_back(nlohmann::json::parse(line));
  return rows;
}

TEST_F(Pipeline, SftWritesBothLayoutsReproducibly) {
  auto run = [&](const std::string& out, const std::string& seed) {
    return RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out", out,
                      "--reward-units", "fraction", "--seed", seed, "--top-k", "2"});
  };
  auto r = run(*dir_ / "sft1", "5");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("reasoning"), std::string::npos) << r.out;  // the distribution table
  auto rows = ReadJsonl(*dir_ / "sft1/messages.jsonl");
  ASSERT_FALSE(rows.empty());
  auto stats = nlohmann::json::parse(testing::ReadFile(*dir_ / "sft1/stats.json"));
  EXPECT_EQ(stats["examples"].get<size_t>(), rows.size());
  EXPECT_NE(stats["frames"].get<std::string>().find("only 2 camera"), std::string::npos);
  int64_t abstain_rows = 0;
  for (const auto& row : rows) {
    const auto& user = row["messages"][0]["content"];
    ASSERT_EQ(user.size(), 4u);  // three frames + the task
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(fs::exists(*dir_ / ("sft1/" + user[k]["image_url"]["url"].get<std::string>())));
    const std::string task = user[3]["text"];
    const std::string target = row["messages"][1]["content"];
    if (task == (*tasks_)[1]) {
      EXPECT_EQ(target, "") << "abstain task must get an empty target";
      ++abstain_rows;
    } else {
      EXPECT_FALSE(target.empty());
    }
  }
  EXPECT_EQ(stats["abstains"].get<int64_t>(), abstain_rows);
  EXPECT_GT(abstain_rows, 0);
  // top-k = 2: task 0 only ever gets reasoning or scene_composition.
  for (const auto& [k, v] : stats["tasks"][(*tasks_)[0]]["histogram"].items())
    EXPECT_TRUE(k == "reasoning" || k == "scene_composition") << k;
  auto share = nlohmann::json::parse(testing::ReadFile(*dir_ / "sft1/sharegpt.json"));
  ASSERT_EQ(share.size(), rows.size());
  EXPECT_EQ(share[0]["images"].size(), 3u);
  EXPECT_EQ(share[0]["messages"][0]["content"].get<std::string>().rfind("<image><image><image>", 0), 0u);
  auto info = nlohmann::json::parse(testing::ReadFile(*dir_ / "sft1/dataset_info.json"));
  EXPECT_EQ(info["demian_instructor"]["formatting"], "sharegpt");
  // Same seed, same bytes; the directory must be empty.
  ASSERT_EQ(run(*dir_ / "sft2", "5").exit_code, 0);
  EXPECT_EQ(testing::ReadFile(*dir_ / "sft1/messages.jsonl"), testing::ReadFile(*dir_ / "sft2/messages.jsonl"));
  EXPECT_EQ(run(*dir_ / "sft1", "5").exit_code, 2);  // not empty
  // Units are required.
  EXPECT_EQ(RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out",
                       *dir_ / "sft3"}).exit_code, 2);
}

TEST_F(Pipeline, SftTop1AndDpo) {
  auto top1 = RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out",
                         *dir_ / "top1", "--reward-units", "percent", "--recipe", "top1"});
  ASSERT_EQ(top1.exit_code, 0) << top1.err;
  auto stats = nlohmann::json::parse(testing::ReadFile(*dir_ / "top1/stats.json"));
  for (const auto& [k, v] : stats["tasks"][(*tasks_)[0]]["histogram"].items()) EXPECT_EQ(k, "reasoning");
  std::string upper = (*tasks_)[2];
  for (auto& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (const auto& [k, v] : stats["tasks"][upper]["histogram"].items()) EXPECT_EQ(k, "physical_motion");

  auto dpo = RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out",
                        *dir_ / "dpo", "--reward-units", "percent", "--recipe", "dpo"});
  ASSERT_EQ(dpo.exit_code, 0) << dpo.err;
  auto pairs = ReadJsonl(*dir_ / "dpo/dpo_trl.jsonl");
  ASSERT_FALSE(pairs.empty());
  for (const auto& p : pairs) {
    EXPECT_NE(p["chosen"][0]["content"][0]["text"], p["rejected"][0]["content"][0]["text"]);
    EXPECT_EQ(p["images"].size(), 3u);
  }
  auto ds = nlohmann::json::parse(testing::ReadFile(*dir_ / "dpo/stats.json"));
  EXPECT_EQ(ds["chosen_length"]["count"].get<size_t>(), pairs.size());
  // A tight length balance keeps fewer pairs, each within the ratio.
  auto bal = RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out",
                        *dir_ / "dpo_bal", "--reward-units", "percent", "--recipe", "dpo", "--length-balance", "1.2"});
  ASSERT_EQ(bal.exit_code, 0) << bal.err;
  auto kept = ReadJsonl(*dir_ / "dpo_bal/dpo_trl.jsonl");
  EXPECT_LT(kept.size(), pairs.size());
  for (const auto& p : kept) {
    double c = std::max<size_t>(1, p["chosen"][0]["content"][0]["text"].get<std::string>().size());
    double r = std::max<size_t>(1, p["rejected"][0]["content"][0]["text"].get<std::string>().size());
    EXPECT_LE(std::max(c, r) / std::min(c, r), 1.2);
  }
}

TEST_F(Pipeline, MixIsReadableWithExpectedPrompts) {
  auto r = RunDemian({"mix", "--store", *dir_ / "st.duckdb", "--out", *dir_ / "mix_r", "--condition", "reasoning"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto inspect = RunDemian({"inspect", *dir_ / "mix_r", "--json"});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.err;
  auto src = dataset::Dataset::Open(*ds_);
  ASSERT_TRUE(src.ok());
  auto corpus = LoadCorpus(*dir_ / "st.duckdb", **src);
  ASSERT_TRUE(corpus.ok());
  auto con = sql::Connection::Open(":memory:");
  ASSERT_TRUE(con.ok());
  // Plain SQL: the prompt of each segment's first frame is task + " " + its reasoning caption.
  for (const auto& ep : *corpus) {
    for (const auto& seg : ep.segments) {
      auto t = con->Query("SELECT t.task FROM read_parquet('" + (*dir_ / "mix_r/data") +
                          "/*/*.parquet') d JOIN read_parquet('" + (*dir_ / "mix_r/meta/tasks.parquet") +
                          "') t USING (task_index) WHERE d.episode_index = " + std::to_string(ep.episode) +
                          " AND d.frame_index = " + std::to_string(seg.from));
      ASSERT_TRUE(t.ok()) << t.status().ToString();
      ASSERT_EQ(t->rows(), 1u);
      EXPECT_EQ(t->String(0, 0), ep.task + " " + seg.captions.at("reasoning"));
    }
  }
  // Column types unchanged.
  auto types = [&](const std::string& root) {
    auto t = con->Query("SELECT column_name, column_type FROM (DESCRIBE SELECT * FROM read_parquet('" + root +
                        "/data/*/*.parquet'))");
    std::string s;
    for (size_t i = 0; i < t->rows(); ++i) s += t->String(0, i) + ":" + t->String(1, i) + ";";
    return s;
  };
  EXPECT_EQ(types(*ds_), types(*dir_ / "mix_r"));
  // Episode rows list the prompts they use; the reader's episode task is the annotated prompt.
  auto mixed = dataset::Dataset::Open(*dir_ / "mix_r");
  ASSERT_TRUE(mixed.ok());
  EXPECT_EQ((*mixed)->episodes()[0].task.rfind((*src)->episodes()[0].task + " ", 0), 0u);
  EXPECT_TRUE(fs::is_symlink(*dir_ / "mix_r/videos/observation.images.front/chunk-000/file-000.mp4"));
  // baseline: the original prompts.
  auto b = RunDemian({"mix", "--store", *dir_ / "st.duckdb", "--out", *dir_ / "mix_b", "--condition", "baseline"});
  ASSERT_EQ(b.exit_code, 0) << b.err;
  auto bj = nlohmann::json::parse(b.out);
  EXPECT_EQ(bj["tasks"].get<int64_t>(), (*src)->info().total_tasks);
  EXPECT_EQ(RunDemian({"mix", "--store", *dir_ / "st.duckdb", "--out", *dir_ / "mix_x", "--condition", "bogus"}).exit_code, 2);
}

// Uniform mixture: pooled over seeds, the five conditions are drawn equally often (chi-square,
// 4 degrees of freedom, p = 0.001 critical value 18.47).
TEST_F(Pipeline, MixConditionsAreUniform) {
  std::map<std::string, int64_t> total;
  int64_t n = 0;
  for (uint64_t seed = 0; seed < 25; ++seed) {
    MixOptions o;
    o.store = *dir_ / "st.duckdb";
    o.out = *dir_ / ("mix_u" + std::to_string(seed));
    o.seed = seed;
    auto s = BuildMix(o);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->fallbacks, 0);
    for (const auto& [c, k] : s->conditions) total[c] += k;
    n += s->segments;
    fs::remove_all(o.out);
  }
  double chi = 0;
  for (const auto& c : results::kTrainingConditions) {
    double e = n / 5.0, o = static_cast<double>(total[std::string(c)]);
    chi += (o - e) * (o - e) / e;
  }
  EXPECT_LT(chi, 18.47) << n << " segments";
}

TEST_F(Pipeline, InstructAnswersFromTheStore) {
  // The SFT images double as query frames.
  ASSERT_EQ(RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out",
                       *dir_ / "q", "--reward-units", "percent"}).exit_code, 0);
  auto rows = ReadJsonl(*dir_ / "q/messages.jsonl");
  std::string img;
  for (const auto& row : rows)
    if (row["messages"][0]["content"][3]["text"] == (*tasks_)[0]) img = *dir_ / ("q/" + row["messages"][0]["content"][0]["image_url"]["url"].get<std::string>());
  ASSERT_FALSE(img.empty());
  auto a = RunDemian({"instruct", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--task",
                      (*tasks_)[0], "--image", img, "--explain"});
  ASSERT_EQ(a.exit_code, 0) << a.err;
  EXPECT_FALSE(a.out.empty());
  EXPECT_NE(a.err.find("aspect reasoning"), std::string::npos) << a.err;
  auto ab = RunDemian({"instruct", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--task",
                       (*tasks_)[1], "--explain"});
  ASSERT_EQ(ab.exit_code, 0) << ab.err;
  EXPECT_EQ(ab.out, "");
  EXPECT_NE(ab.err.find("abstain"), std::string::npos);
  auto ev = RunDemian({"instruct", "--evaluate", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv"});
  ASSERT_EQ(ev.exit_code, 0) << ev.err;
  auto j = nlohmann::json::parse(ev.out);
  EXPECT_GT(j["queries"].get<int>(), 0);
  EXPECT_EQ(j["abstain_precision"], 1.0);
  EXPECT_EQ(j["oracle_agreement"], 1.0);
  EXPECT_EQ(RunDemian({"instruct", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--task",
                       "x", "--image", *dir_ / "missing.jpg"}).exit_code, 1);
  EXPECT_EQ(RunDemian({"instruct", "--task", "x"}).exit_code, 2);  // needs --store/--rewards
}

// `--backend openai`: the same inputs (three frames + task) to a served instructor, here the fake
// VLM server in instructor mode; its answer is validated like an annotation reply.
TEST_F(Pipeline, InstructAsksAServedInstructor) {
  ASSERT_EQ(RunDemian({"sft", "--store", *dir_ / "st.duckdb", "--rewards", *dir_ / "results.csv", "--out",
                       *dir_ / "q2", "--reward-units", "percent"}).exit_code, 0);
  auto rows = ReadJsonl(*dir_ / "q2/messages.jsonl");
  ASSERT_FALSE(rows.empty());
  std::vector<std::string> images;
  for (int i = 0; i < 3; ++i)
    images.push_back(*dir_ / ("q2/" + rows[0]["messages"][0]["content"][i]["image_url"]["url"].get<std::string>()));
  ::setenv("DEMIAN_TEST_INSTRUCTOR_KEY", "sk-instructor", 1);
  auto serve = [](std::vector<std::string> extra) {
    std::vector<std::string> argv = {testing::ToolBin("fake_vlm_server"), "--port", "0", "--model", "ins-2b",
                                     "--require-key-env", "DEMIAN_TEST_INSTRUCTOR_KEY"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    auto bg = std::make_unique<testing::Background>(argv);
    int port = testing::StartServerPort(*bg);
    return std::make_pair(std::move(bg), port);
  };
  auto ask = [&](int port, const std::string& task) {
    std::vector<std::string> argv = {"instruct", "--backend", "openai", "--endpoint",
                                     "http://127.0.0.1:" + std::to_string(port) + "/v1", "--model", "ins-2b",
                                     "--api-key-env", "DEMIAN_TEST_INSTRUCTOR_KEY", "--task", task, "--explain"};
    for (const auto& img : images) argv.insert(argv.end(), {"--image", img});
    return RunDemian(argv);
  };
  {
    auto [server, port] = serve({"--instructor-answer", "Grasp the {task} handle first."});
    ASSERT_GT(port, 0);
    auto a = ask(port, "open the drawer");
    ASSERT_EQ(a.exit_code, 0) << a.err;
    EXPECT_EQ(a.out, "Grasp the open the drawer handle first.\n");
    auto stats = nlohmann::json::parse(testing::HttpGet(port, "/stats"));
    EXPECT_EQ(stats["instructor"], 1);
    EXPECT_EQ(stats["violations"], 0) << stats.dump();  // three JPEG frames, the task last, the key
    EXPECT_EQ(a.err.find("sk-instructor"), std::string::npos);  // the key never reaches the log
  }
  {
    auto [server, port] = serve({"--instructor-answer", ""});
    auto a = ask(port, "open the drawer");
    ASSERT_EQ(a.exit_code, 0) << a.err;
    EXPECT_EQ(a.out, "");  // abstain prints nothing
    EXPECT_NE(a.err.find("abstained"), std::string::npos) << a.err;
  }
  {
    auto [server, port] = serve({"--instructor-answer", "x", "--fault", "sentences3"});
    auto a = ask(port, "open the drawer");
    EXPECT_EQ(a.exit_code, 1);
    EXPECT_NE(a.err.find("sentences"), std::string::npos) << a.err;
  }
  {
    auto [server, port] = serve({"--instructor-answer", "x"});
    auto a = RunDemian({"instruct", "--backend", "openai", "--endpoint",
                        "http://127.0.0.1:" + std::to_string(port) + "/v1", "--api-key-env", "NO_SUCH_KEY_VAR",
                        "--task", "t"});
    EXPECT_EQ(a.exit_code, 2);  // a configuration error: the key is missing or wrong
    EXPECT_NE(a.err.find("HTTP 401"), std::string::npos) << a.err;
  }
  ::unsetenv("DEMIAN_TEST_INSTRUCTOR_KEY");
}

// The second Build reads the embeddings from the cache: it works even where the frames cannot be
// decoded any more, and gives the same index. A corrupt cache is rebuilt, not trusted.
TEST_F(Pipeline, IndexEmbeddingsAreCachedBesideTheStore) {
  auto table = results::LoadRewards(*dir_ / "results.csv");
  ASSERT_TRUE(table.ok());
  testing::TempDir tmp("embcache");
  InstructorOptions o;
  o.embedding_cache = tmp / "index.embeddings";
  auto first = EmbeddedInstructor::Build(*dir_ / "st.duckdb", *ds_, *table, o);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  ASSERT_TRUE(std::filesystem::exists(o.embedding_cache));
  // A copy of the dataset without its videos: decoding is impossible, the cache suffices.
  std::filesystem::copy(*ds_, tmp / "ds", std::filesystem::copy_options::recursive);
  std::filesystem::remove_all(tmp / "ds/videos");
  auto second = EmbeddedInstructor::Build(*dir_ / "st.duckdb", tmp / "ds", *table, o);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  ASSERT_EQ(second->entries().size(), first->entries().size());
  for (size_t i = 0; i < first->entries().size(); ++i)
    EXPECT_EQ(second->entries()[i].embedding, first->entries()[i].embedding);
  o.embedding_cache = "none";
  EXPECT_FALSE(EmbeddedInstructor::Build(*dir_ / "st.duckdb", tmp / "ds", *table, o).ok());  // no cache: needs frames
  o.embedding_cache = tmp / "index.embeddings";
  testing::WriteFile(o.embedding_cache, "garbage");
  auto rebuilt = EmbeddedInstructor::Build(*dir_ / "st.duckdb", *ds_, *table, o);
  ASSERT_TRUE(rebuilt.ok()) << rebuilt.status().ToString();
  EXPECT_EQ(rebuilt->entries()[0].embedding, first->entries()[0].embedding);
  EXPECT_TRUE(LoadEmbeddingCache(o.embedding_cache, kEmbeddingDim).ok());  // rewritten
}

int PortOf(const std::string& line) {
  auto j = nlohmann::json::parse(line, nullptr, false);
  if (j.is_object() && j.contains("port") && j["port"].is_number_integer()) return j["port"].get<int>();
  return 0;
}

// Through the proxy: fixed:reasoning splices the store's reasoning caption after the task.
TEST_F(Pipeline, ServeFixedAspectThroughTheProxy) {
  testing::Background policy({testing::ToolBin("fake_policy_server"), "--port", "0"});
  int upstream = PortOf(policy.ReadLine());
  ASSERT_GT(upstream, 0);
  testing::Background proxy({testing::DemianBin(), "serve", "--upstream", "ws://127.0.0.1:" + std::to_string(upstream),
                             "--listen", "127.0.0.1:0", "--instructor", "fixed:reasoning", "--store",
                             *dir_ / "st.duckdb"});
  int port = PortOf(proxy.ReadLine(60000));
  ASSERT_GT(port, 0);
  auto c = testing::Run({testing::ToolBin("robot_client"), "--url", "ws://127.0.0.1:" + std::to_string(port),
                         "--steps", "30", "--prompt", (*tasks_)[0], "--cameras", "2", "--image-size", "48"});
  ASSERT_EQ(c.exit_code, 0) << c.err;
  auto j = nlohmann::json::parse(c.out.substr(c.out.find('{')));
  auto src = dataset::Dataset::Open(*ds_);
  ASSERT_TRUE(src.ok());
  auto corpus = LoadCorpus(*dir_ / "st.duckdb", **src);
  ASSERT_TRUE(corpus.ok());
  std::set<std::string> expected;
  for (const auto& ep : *corpus)
    if (ep.task == (*tasks_)[0]) expected.insert(ep.task + " " + ep.segments[0].captions.at("reasoning"));
  ASSERT_FALSE(j["prompts"].empty());
  EXPECT_TRUE(expected.count(j["prompts"].back().get<std::string>())) << j["prompts"].back();
}

}  // namespace instruct_test
}  // namespace
}  // namespace demian::instruct
