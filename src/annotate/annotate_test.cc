// Black-box tests of `demian annotate` / `export` / `merge` / `cost`, run the way a user runs
// them, on a sample dataset the test generates and on the shared fixtures.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <set>
#include <random>
#include <sstream>

#include <signal.h>
#include <unistd.h>

#include "sql/duck.h"
#include "testing/testing.h"

namespace demian {
namespace {
namespace annotate_test {

using testing::RunDemian;
using testing::TempDir;

// One small sample dataset per test binary run (generation renders with MuJoCo).
// Shared by every test process of the run (testing::SampleDataset); read-only.
const std::string& SampleDataset() {
  static std::string path = [] {
    std::string error;
    std::string out = demian::testing::SampleDataset({"--episodes", "4", "--size", "64x64"}, "sample", &error);
    if (out.empty()) ADD_FAILURE() << "demian sample failed: " << error;
    return out;
  }();
  return path;
}

struct StoreRows {
  std::map<std::pair<std::string, std::string>, std::pair<std::string, std::string>> ann;  // (seg, aspect) -> (status, text)
  int64_t segments = 0;
  int64_t annotation_rows = 0;
};

StoreRows ReadStore(const std::string& path) {
  StoreRows rows;
  auto con = sql::Connection::Open(":memory:");
  EXPECT_TRUE(con.ok());
  EXPECT_TRUE(con->Execute("ATTACH " + sql::Quote(path) + " AS s (READ_ONLY)").ok());
  auto t = con->Query("SELECT segment_id, aspect, status, COALESCE(text, '') FROM s.annotations");
  EXPECT_TRUE(t.ok()) << t.status().ToString();
  if (!t.ok()) return rows;
  rows.annotation_rows = static_cast<int64_t>(t->rows());
  for (size_t r = 0; r < t->rows(); ++r)
    rows.ann[{t->String(0, r), t->String(1, r)}] = {t->String(2, r), t->String(3, r)};
  auto s = con->Query("SELECT count(*) FROM s.segments");
  EXPECT_TRUE(s.ok());
  if (s.ok()) rows.segments = s->Int(0, 0);
  return rows;
}

nlohmann::json LastJsonLine(const std::string& out) {
  std::istringstream ss(out);
  std::string line, last;
  while (std::getline(ss, line))
    if (!line.empty() && line[0] == '{') last = line;
  return nlohmann::json::parse(last.empty() ? "{}" : last);
}

TEST(Annotate, KinematicOnSampleThenResumeSkipsEverything) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  TempDir dir("annotate");
  std::string store = dir / "a.duckdb";
  auto r = RunDemian({"annotate", ds, "--store", store, "--strategy", "gripper", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto summary = LastJsonLine(r.out);
  auto rows = ReadStore(store);
  ASSERT_GT(rows.segments, 0);
  EXPECT_EQ(rows.annotation_rows, rows.segments * 4);
  EXPECT_EQ(summary["planned"].get<int64_t>(), rows.segments * 4);
  EXPECT_EQ(summary["ffmpeg_load_cpu_seconds"].get<double>(), 0.0);  // no frames: FFmpeg is never loaded
  int ok = 0;
  for (const auto& [key, value] : rows.ann) {
    const auto& [status, text] = value;
    if (status == "ok") {
      ok++;
      EXPECT_FALSE(text.empty()) << key.first << " " << key.second;
    }
    // The sample dataset ships object lists, so even the scene is known; nothing may fail.
    EXPECT_NE(status, "failed") << key.first << " " << key.second << " " << text;
  }
  EXPECT_GT(ok, 0);

  auto again = RunDemian({"annotate", ds, "--store", store, "--strategy", "gripper", "-q"});
  ASSERT_EQ(again.exit_code, 0) << again.err;
  auto s2 = LastJsonLine(again.out);
  EXPECT_EQ(s2["planned"].get<int64_t>(), 0);
  EXPECT_EQ(s2["skipped"].get<int64_t>(), rows.segments * 4);
  EXPECT_EQ(ReadStore(store).annotation_rows, rows.annotation_rows);
}

TEST(Annotate, ShardsMergedEqualSingleRun) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  TempDir dir("annotate");
  std::vector<std::string> common = {"--strategy", "gripper", "-q"};
  auto run = [&](std::vector<std::string> args) {
    args.insert(args.end(), common.begin(), common.end());
    auto r = RunDemian(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
  };
  run({"annotate", ds, "--store", dir / "single.duckdb"});
  run({"annotate", ds, "--store", dir / "s0.duckdb", "--shard", "0/3"});
  run({"annotate", ds, "--store", dir / "s1.duckdb", "--shard", "1/3"});
  run({"annotate", ds, "--store", dir / "s2.duckdb", "--shard", "2/3"});
  auto shard0 = ReadStore(dir / "s0.duckdb");
  auto shard1 = ReadStore(dir / "s1.duckdb");
  auto m = RunDemian({"merge", dir / "merged.duckdb", dir / "s0.duckdb", dir / "s1.duckdb", dir / "s2.duckdb"});
  ASSERT_EQ(m.exit_code, 0) << m.err;
  auto single = ReadStore(dir / "single.duckdb");
  auto merged = ReadStore(dir / "merged.duckdb");
  EXPECT_EQ(merged.segments, single.segments);
  EXPECT_EQ(merged.ann, single.ann);
  // Shards are disjoint.
  for (const auto& [k, v] : shard0.ann) EXPECT_FALSE(shard1.ann.count(k)) << k.first;
}

// The job plans block by block (--block-segments); tiny blocks must give exactly what one
// block gives: the same rows, the same summary counts, with --shard and --limit, and a resume
// that skips everything.
TEST(Annotate, SmallBlocksGiveTheSameStoreAndSummary) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  TempDir dir("annotate");
  auto run = [&](const std::string& store, std::vector<std::string> extra) {
    std::vector<std::string> args = {"annotate", ds, "--store", dir / store, "--strategy", "gripper", "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    auto r = RunDemian(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return LastJsonLine(r.out);
  };
  auto counts = [](const nlohmann::json& j) {
    return std::vector<int64_t>{j.value("segments_total", int64_t{-1}), j.value("segments_shard", int64_t{-1}),
                                j.value("planned", int64_t{-1}), j.value("skipped", int64_t{-1})};
  };
  for (const std::vector<std::string>& variant :
       {std::vector<std::string>{}, {"--shard", "1/2"}, {"--limit", "3"}, {"--shard", "0/2", "--limit", "2"}}) {
    std::string name;
    for (const auto& v : variant) name += v;
    for (auto& c : name)
      if (c == '/') c = '_';
    auto one = run("one" + name + ".duckdb", variant);
    std::vector<std::string> tiny_args = variant;
    tiny_args.insert(tiny_args.end(), {"--block-segments", "1"});
    auto tiny = run("tiny" + name + ".duckdb", tiny_args);
    EXPECT_EQ(counts(tiny), counts(one)) << name;
    auto a = ReadStore(dir / ("one" + name + ".duckdb"));
    auto b = ReadStore(dir / ("tiny" + name + ".duckdb"));
    EXPECT_GT(a.segments, 0) << name;
    EXPECT_EQ(b.segments, a.segments) << name;
    EXPECT_EQ(b.ann, a.ann) << name;
    // A resume in tiny blocks skips everything the first run did.
    auto again = run("tiny" + name + ".duckdb", tiny_args);
    EXPECT_EQ(again.value("planned", int64_t{-1}), 0) << name;
    EXPECT_EQ(again.value("skipped", int64_t{-1}), one.value("planned", int64_t{-2})) << name;
  }
  // --limit counts this shard's segments in dataset order, whatever the blocks.
  auto limited = run("limit-only.duckdb", {"--limit", "3", "--block-segments", "2"});
  EXPECT_EQ(limited.value("segments_shard", int64_t{-1}), 3);
  EXPECT_EQ(limited.value("planned", int64_t{-1}), 12);
}

TEST(Annotate, ExportsJsonlParquetAndLeRobot) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  TempDir dir("annotate");
  std::string store = dir / "a.duckdb";
  ASSERT_EQ(RunDemian({"annotate", ds, "--store", store, "--strategy", "gripper", "-q"}).exit_code, 0);
  auto rows = ReadStore(store);

  auto j = RunDemian({"export", store, "--format", "jsonl", "--out", dir / "a.jsonl"});
  ASSERT_EQ(j.exit_code, 0) << j.err;
  std::istringstream lines(testing::ReadFile(dir / "a.jsonl"));
  std::string line;
  int64_t records = 0;
  while (std::getline(lines, line)) {
    if (line.empty()) continue;
    auto rec = nlohmann::json::parse(line);
    records++;
    for (const char* key : {"segment_id", "episode_index", "from_frame", "to_frame", "label", "annotations"})
      EXPECT_TRUE(rec.contains(key)) << key;
    auto pm = rec["annotations"]["physical_motion"];
    ASSERT_TRUE(pm.is_object());
    auto key = std::make_pair(rec["segment_id"].get<std::string>(), std::string("physical_motion"));
    EXPECT_EQ(pm["status"].get<std::string>(), rows.ann[key].first);
  }
  EXPECT_EQ(records, rows.segments);

  ASSERT_EQ(RunDemian({"export", store, "--format", "parquet", "--out", dir / "a.parquet"}).exit_code, 0);
  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  auto t = con->Query("SELECT count(*), count(annotations.arm_pose.text) FROM read_parquet(" +
                      sql::Quote(dir / "a.parquet") + ")");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->Int(0, 0), rows.segments);

  auto l = RunDemian({"export", store, "--format", "lerobot", "--out", dir / "lerobot"});
  ASSERT_EQ(l.exit_code, 0) << l.err;
  auto inspect = RunDemian({"inspect", dir / "lerobot", "--json"});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.err;
  auto src_inspect = RunDemian({"inspect", ds, "--json"});
  auto a = nlohmann::json::parse(inspect.out), b = nlohmann::json::parse(src_inspect.out);
  EXPECT_EQ(a["frames"], b["frames"]);
  EXPECT_EQ(a["episodes"], b["episodes"]);
  // Column types are unchanged; language rows sit on the frames of their segment.
  std::string src_glob = sql::Quote(ds + "/data/*/*.parquet"), out_glob = sql::Quote(dir / "lerobot/data/*/*.parquet");
  auto src_types = con->Query("SELECT column_name, column_type FROM (DESCRIBE SELECT * FROM read_parquet(" + src_glob + ")) ORDER BY 1");
  auto out_types = con->Query("SELECT column_name, column_type FROM (DESCRIBE SELECT * EXCLUDE (language_persistent, language_events) FROM read_parquet(" + out_glob + ")) ORDER BY 1");
  ASSERT_TRUE(src_types.ok() && out_types.ok()) << out_types.status().ToString();
  ASSERT_EQ(src_types->rows(), out_types->rows());
  for (size_t r = 0; r < src_types->rows(); ++r) {
    EXPECT_EQ(src_types->String(0, r), out_types->String(0, r));
    EXPECT_EQ(src_types->String(1, r), out_types->String(1, r)) << src_types->String(0, r);
  }
  auto lang = con->Query("SELECT count(*), count(DISTINCT episode_index) FROM (SELECT episode_index, unnest(language_persistent) AS l FROM read_parquet(" + out_glob + ")) WHERE l.role = 'assistant' AND l.style = 'physical_motion'");
  ASSERT_TRUE(lang.ok()) << lang.status().ToString();
  auto frames = con->Query("SELECT count(*) FROM read_parquet(" + src_glob + ")");
  EXPECT_EQ(lang->Int(0, 0), frames->Int(0, 0));  // every frame carries its segment's motion caption
  std::error_code ec;
  bool linked = false;
  for (auto& e : std::filesystem::recursive_directory_iterator(dir / "lerobot/videos", ec))
    if (e.is_symlink()) linked = true;
  EXPECT_TRUE(linked);
}

TEST(Annotate, CostPaperPresetReproducesTheSeed) {
  auto r = RunDemian({"cost", "--preset", "paper", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j["flops_per_call"].get<double>(), 5.0e13, 0.05e13);
  EXPECT_NEAR(j["flops_per_aspect"].get<double>(), 5.0e19, 0.05e19);
  EXPECT_NEAR(j["dollars_per_aspect"].get<double>(), 1.1e3, 0.05e3);
  auto human = RunDemian({"cost", "--preset", "paper"});
  EXPECT_NE(human.out.find("5.0e+13"), std::string::npos) << human.out;
  EXPECT_NE(human.out.find("$1.1K"), std::string::npos) << human.out;
  // 256x256 frames cost 64 + 2 tokens each under Qwen3-VL's 32x32-pixel rule.
  auto est = RunDemian({"cost", "--segments", "10", "--frames", "10", "--width", "256", "--height", "256",
                        "--text-tokens", "0", "--aspects", "1", "--json"});
  ASSERT_EQ(est.exit_code, 0) << est.err;
  EXPECT_EQ(nlohmann::json::parse(est.out)["tokens_in_per_call"].get<int64_t>(), 660);
}

TEST(Annotate, UsageAndInputErrors) {
  TempDir dir("annotate");
  auto missing = RunDemian({"annotate", dir / "nope", "--store", dir / "s.duckdb"});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("nope"), std::string::npos) << missing.err;
  auto bad_shard = RunDemian({"annotate", dir / "nope", "--store", dir / "s.duckdb", "--shard", "3/2"});
  EXPECT_EQ(bad_shard.exit_code, 2) << bad_shard.err;
  auto no_endpoint = RunDemian({"annotate", dir / "nope", "--store", dir / "s.duckdb", "--backend", "openai"});
  EXPECT_EQ(no_endpoint.exit_code, 2) << no_endpoint.err;
  EXPECT_NE(no_endpoint.err.find("--endpoint"), std::string::npos);
}

TEST(Annotate, JointOnlyFixtureNamesJoints) {
  DEMIAN_FIXTURE_OR_SKIP(rebot, "lerobot/rebot_devarm_v30");
  TempDir dir("annotate");
  auto r = RunDemian({"annotate", rebot, "--store", dir / "r.duckdb", "--strategy", "episode", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto rows = ReadStore(dir / "r.duckdb");
  ASSERT_EQ(rows.segments, 1);
  bool found = false;
  for (const auto& [k, v] : rows.ann) {
    if (k.second == "physical_motion") {
      found = true;
      EXPECT_EQ(v.first, "ok");
      // Joint-only robot: joint names, never invented Cartesian directions.
      EXPECT_TRUE(v.second.find("shoulder") != std::string::npos || v.second.find("elbow") != std::string::npos ||
                  v.second.find("wrist") != std::string::npos) << v.second;
      EXPECT_EQ(v.second.find("forward"), std::string::npos) << v.second;
    }
    if (k.second == "scene_composition") EXPECT_EQ(v.first, "unavailable");  // no metadata: never invented
  }
  EXPECT_TRUE(found);
}


// --- the openai backend end to end, against the fake VLM server (tools/fake_vlm_server) -------

struct FakeVlm {
  explicit FakeVlm(std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {testing::ToolBin("fake_vlm_server"), "--port", "0"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    server = std::make_unique<testing::Background>(argv);
    port = testing::StartServerPort(*server);
  }
  std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port) + "/v1"; }
  nlohmann::json Stats() const {
    std::string body = testing::HttpGet(port, "/stats");
    return nlohmann::json::parse(body.empty() ? "{}" : body, nullptr, false);
  }
  std::unique_ptr<testing::Background> server;
  int port = 0;
};

TEST(AnnotateOpenAi, FullRunAgainstFakeServerIsValidAndGrounded) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  FakeVlm vlm({"--model", "fake-vl", "--report-cached"});
  ASSERT_GT(vlm.port, 0);
  TempDir dir("annotate-openai");
  std::string store = dir / "a.duckdb";
  auto r = RunDemian({"annotate", ds, "--store", store, "--backend", "openai", "--endpoint", vlm.endpoint(),
                      "--model", "fake-vl", "--concurrency", "8", "--frames", "4", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Loading FFmpeg is decode CPU (common/cpu_stages.h), also reported on its own.
  const auto summary = LastJsonLine(r.out);
  EXPECT_GT(summary["ffmpeg_load_cpu_seconds"].get<double>(), 0.0);
  EXPECT_LE(summary["ffmpeg_load_cpu_seconds"].get<double>(), summary["cpu_seconds"]["decode"].get<double>());
  auto stats = vlm.Stats();
  EXPECT_EQ(stats["violations"].get<int64_t>(), 0) << stats.dump();
  auto rows = ReadStore(store);
  EXPECT_EQ(rows.annotation_rows, rows.segments * 4);
  for (const auto& [k, v] : rows.ann) EXPECT_EQ(v.first, "ok") << k.first << " " << k.second;
  {
    auto con = sql::Connection::Open(":memory:");
    ASSERT_TRUE(con->Execute("ATTACH " + sql::Quote(store) + " AS s (READ_ONLY)").ok());
    auto g = con->Query("SELECT count(*) FILTER (WHERE grounding IS NOT NULL), count(*) FILTER (WHERE tokens_in > 0), "
                        "count(*) FILTER (WHERE tokens_cached IS NOT NULL) FROM s.annotations");
    ASSERT_TRUE(g.ok());
    EXPECT_EQ(g->Int(0, 0), rows.segments * 2);  // physical_motion and arm_pose are checked
    EXPECT_EQ(g->Int(1, 0), rows.segments * 4);
    EXPECT_EQ(g->Int(2, 0), rows.segments * 4);  // the server reported cached tokens
  }
  // The summary's measured cost is what `demian cost --store` reads back.
  auto cost = RunDemian({"cost", "--store", store, "--json"});
  ASSERT_EQ(cost.exit_code, 0) << cost.err;
  auto cj = nlohmann::json::parse(cost.out);
  EXPECT_EQ(cj["runs"][0]["tokens_in"].get<int64_t>(), LastJsonLine(r.out)["tokens_in"].get<int64_t>());
}

// The shared prompt layout (prompts.h): a prefix-caching server prefills a segment's frames once
// and the aspect definitions once per run, so the cached share of the prompt tokens is higher
// than with each call's definition inline; the layouts are stored under different prompt
// hashes, and the shared hashes do not depend on which aspects a run selects.
TEST(AnnotateOpenAi, SharedPromptLayoutIsPrefixCachedAndResumesPerLayout) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  TempDir dir("annotate-layout");
  auto cached_share = [&](const std::string& layout, const std::string& store) {
    FakeVlm vlm({"--model", "fake-vl", "--report-cached"});  // a fresh cache per layout
    auto r = RunDemian({"annotate", ds, "--store", store, "--backend", "openai", "--endpoint", vlm.endpoint(),
                        "--model", "fake-vl", "--frames", "4", "--prompt-layout", layout, "-q"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    auto j = LastJsonLine(r.out);
    EXPECT_EQ(j["failed"].get<int64_t>(), 0) << r.out;
    return static_cast<double>(j["tokens_cached"].get<int64_t>()) / j["tokens_in"].get<double>();
  };
  std::string store = dir / "a.duckdb";
  double shared = cached_share("shared", store);
  double inline_share = cached_share("inline", dir / "b.duckdb");
  EXPECT_GT(shared, inline_share + 0.05) << "shared " << shared << ", inline " << inline_share;
  EXPECT_GT(shared, 0.72);

  FakeVlm vlm({"--model", "fake-vl"});
  auto rerun = [&](std::vector<std::string> extra) {
    std::vector<std::string> argv = {"annotate", ds, "--store", store, "--backend", "openai", "--endpoint",
                                     vlm.endpoint(), "--model", "fake-vl", "--frames", "4", "-q"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    auto r = RunDemian(argv);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return LastJsonLine(r.out);
  };
  auto segments = ReadStore(store).segments;
  auto one = rerun({"--aspects", "physical_motion"});  // same hashes as the four-aspect run
  EXPECT_EQ(one["planned"].get<int64_t>(), 0);
  EXPECT_EQ(one["skipped"].get<int64_t>(), segments);
  auto other = rerun({"--prompt-layout", "inline"});  // another layout is another prompt
  EXPECT_EQ(other["planned"].get<int64_t>(), segments * 4);
  auto again = rerun({});
  EXPECT_EQ(again["planned"].get<int64_t>(), 0);  // shared is the default
}

TEST(AnnotateOpenAi, BadRepliesAreStoredAsFailedNeverAsOk) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  FakeVlm vlm({"--fault", "sentences3"});
  ASSERT_GT(vlm.port, 0);
  TempDir dir("annotate-openai");
  std::string store = dir / "a.duckdb";
  auto r = RunDemian({"annotate", ds, "--store", store, "--backend", "openai", "--endpoint", vlm.endpoint(),
                      "--model", "m", "--frames", "2", "--aspects", "arm_pose", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto rows = ReadStore(store);
  ASSERT_GT(rows.annotation_rows, 0);
  for (const auto& [k, v] : rows.ann) EXPECT_EQ(v.first, "failed") << v.second;
  {
    auto con = sql::Connection::Open(":memory:");
    ASSERT_TRUE(con->Execute("ATTACH " + sql::Quote(store) + " AS s (READ_ONLY)").ok());
    auto e = con->Query("SELECT min(error), min(attempts) FROM s.annotations");
    ASSERT_TRUE(e.ok());
    EXPECT_NE(e->String(0, 0).find("sentence"), std::string::npos) << e->String(0, 0);
  }
  EXPECT_GE(vlm.Stats()["corrections"].get<int64_t>(), rows.annotation_rows);  // one corrective retry each

  // --retry-failed against a healthy server turns every failure into ok; a plain rerun does not.
  FakeVlm good;
  auto plain = RunDemian({"annotate", ds, "--store", store, "--backend", "openai", "--endpoint", good.endpoint(),
                          "--model", "m", "--frames", "2", "--aspects", "arm_pose", "-q"});
  ASSERT_EQ(plain.exit_code, 0);
  EXPECT_EQ(LastJsonLine(plain.out)["planned"].get<int64_t>(), 0);
  auto retry = RunDemian({"annotate", ds, "--store", store, "--backend", "openai", "--endpoint", good.endpoint(),
                          "--model", "m", "--frames", "2", "--aspects", "arm_pose", "--retry-failed", "-q"});
  ASSERT_EQ(retry.exit_code, 0) << retry.err;
  for (const auto& [k, v] : ReadStore(store).ann) EXPECT_EQ(v.first, "ok");
}

TEST(AnnotateOpenAi, KillDashNineThenRerunLosesNothing) {
  const std::string& ds = SampleDataset();
  ASSERT_FALSE(ds.empty());
  FakeVlm vlm({"--delay-ms", "60"});
  ASSERT_GT(vlm.port, 0);
  TempDir dir("annotate-kill");
  std::string store = dir / "a.duckdb";
  const int concurrency = 4;
  std::vector<std::string> args = {testing::DemianBin(), "annotate", ds, "--store", store, "--backend", "openai",
                                   "--endpoint", vlm.endpoint(), "--model", "m", "--frames", "2",
                                   "--concurrency", std::to_string(concurrency), "--commit-ms", "20", "-q"};
  int64_t total = -1;
  {
    testing::Background job(args);
    ASSERT_TRUE(job.running());
    // Kill once some, but not all, replies have been served, at an arbitrary moment after that.
    for (int i = 0; i < 400; ++i) {
      usleep(10000);
      auto st = vlm.Stats();
      if (st.contains("ok") && st["ok"].get<int64_t>() >= 6) break;
    }
    usleep(static_cast<useconds_t>(1000 * (std::random_device{}() % 100)));
    job.Stop(SIGKILL);
  }
  int64_t served = vlm.Stats()["ok"].get<int64_t>();
  auto after_kill = ReadStore(store);
  // Every request the server took is in the store, except those in flight at the kill: at most
  // `concurrency` HTTP requests, plus the replies waiting for or inside the writer's current
  // group commit (each at most `concurrency`, as no more can arrive meanwhile: the 20 ms
  // window is shorter than the server's 60 ms). See job.h.
  EXPECT_GT(after_kill.annotation_rows + 3 * concurrency, served) << "served " << served;
  EXPECT_LE(after_kill.annotation_rows, served);
  auto r = RunDemian(std::vector<std::string>(args.begin() + 1, args.end()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto final_rows = ReadStore(store);
  total = final_rows.segments * 4;
  EXPECT_EQ(final_rows.annotation_rows, total);  // every annotation exactly once (primary key)
  for (const auto& [k, v] : final_rows.ann) EXPECT_EQ(v.first, "ok");
  EXPECT_EQ(LastJsonLine(r.out)["skipped"].get<int64_t>(), after_kill.annotation_rows);
}

}  // namespace annotate_test
}  // namespace
}  // namespace demian
