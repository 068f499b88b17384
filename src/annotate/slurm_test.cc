// slurm_test.cc — sharded annotation on a real (single-node, private) Slurm cluster: the shipped
// scripts/slurm/annotate.sbatch as a 4-task array against the fake VLM server, merged and
// compared with a single-process run; and a task cancelled mid-run, resubmitted alone.
// Skips with a one-line reason when not root or Slurm/munge are not installed.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <netdb.h>
#include <arpa/inet.h>

#include <chrono>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>

#include "annotate/job.h"
#include "sql/duck.h"
#include "testing/slurm_cluster.h"
#include "testing/testing.h"

namespace demian {
namespace {
namespace slurm_test {

namespace fs = std::filesystem;
using testing::RunDemian;
using testing::SlurmCluster;
using testing::TempDir;

constexpr int kShards = 4;

// Every row of a store, as comparable values.
struct StoreContent {
  // segment_id -> (dataset_id, episode, from, to, label)
  std::map<std::string, std::tuple<std::string, int64_t, int64_t, int64_t, std::string>> segments;
  // (segment_id, aspect, backend, model, prompt_hash) -> (status, text)
  std::map<std::tuple<std::string, std::string, std::string, std::string, std::string>,
           std::pair<std::string, std::string>>
      annotations;
  int64_t annotation_rows = 0;
};

StoreContent ReadContent(const std::string& path) {
  StoreContent c;
  auto con = sql::Connection::Open(":memory:");
  EXPECT_TRUE(con.ok());
  if (!con.ok()) return c;
  auto at = con->Execute("ATTACH " + sql::Quote(path) + " AS s (READ_ONLY)");
  EXPECT_TRUE(at.ok()) << path << ": " << at.ToString();
  if (!at.ok()) return c;
  auto s = con->Query("SELECT segment_id, dataset_id, episode_index, from_frame, to_frame, label FROM s.segments");
  EXPECT_TRUE(s.ok());
  if (s.ok())
    for (size_t r = 0; r < s->rows(); ++r)
      c.segments[s->String(0, r)] = {s->String(1, r), s->Int(2, r), s->Int(3, r), s->Int(4, r), s->String(5, r)};
  auto a = con->Query("SELECT segment_id, aspect, backend, model, prompt_hash, status, COALESCE(text, '') "
                      "FROM s.annotations");
  EXPECT_TRUE(a.ok());
  if (a.ok()) {
    c.annotation_rows = static_cast<int64_t>(a->rows());
    for (size_t r = 0; r < a->rows(); ++r)
      c.annotations[{a->String(0, r), a->String(1, r), a->String(2, r), a->String(3, r), a->String(4, r)}] = {
          a->String(5, r), a->String(6, r)};
  }
  return c;
}

// True when this host's name resolves to a loopback address, so the job script's default
// endpoint http://$(hostname):PORT/v1 reaches a server bound to 127.0.0.1.
bool HostnameIsLoopback() {
  char host[256] = {0};
  if (gethostname(host, sizeof host - 1) != 0) return false;
  addrinfo hints{}, *res = nullptr;
  hints.ai_family = AF_INET;
  if (getaddrinfo(host, nullptr, &hints, &res) != 0 || !res) return false;
  bool loop = (ntohl(reinterpret_cast<sockaddr_in*>(res->ai_addr)->sin_addr.s_addr) >> 24) == 127;
  freeaddrinfo(res);
  return loop;
}

struct FakeVlm {
  explicit FakeVlm(std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {testing::ToolBin("fake_vlm_server"), "--port", "0", "--model", "fake-vl"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    server = std::make_unique<testing::Background>(argv);
    port = testing::StartServerPort(*server);
  }
  std::unique_ptr<testing::Background> server;
  int port = 0;
};

class SlurmShards : public ::testing::Test {
 protected:
  void SetUp() override {
    if (std::string why = SlurmCluster::Unavailable(); !why.empty()) GTEST_SKIP() << "Slurm: " << why;
    dir_ = std::make_unique<TempDir>("slurm");
    std::string error;
    dataset_ = demian::testing::SampleDataset({"--episodes", "4", "--size", "64x64"}, "sample", &error);
    ASSERT_FALSE(dataset_.empty()) << error;
    cluster_ = std::make_unique<SlurmCluster>(*dir_ / "cluster");
    fs::create_directories(cluster_->dir());
    ASSERT_TRUE(cluster_->Start()) << cluster_->error();
  }
  void TearDown() override {
    if (!cluster_) return;
    bool clean = cluster_->Shutdown();
    EXPECT_TRUE(cluster_->LeftoverPids().empty()) << "processes left behind";
    EXPECT_TRUE(clean) << "a daemon or job process had to be killed\n" << cluster_->LogTails();
    cluster_.reset();
  }

  // The annotate flags shared by the single-process run and the job script.
  std::vector<std::string> CommonFlags(const std::string& concurrency) const {
    return {"--strategy", "gripper", "--frames", "2", "--concurrency", concurrency};
  }

  // The environment annotate.sbatch reads.
  std::vector<std::string> JobEnv(const FakeVlm& vlm, const std::string& concurrency) const {
    std::string args;
    for (const auto& f : CommonFlags(concurrency)) args += (args.empty() ? "" : " ") + f;
    std::vector<std::string> env = {"DEMIAN_BIN=" + testing::DemianBin(), "DEMIAN_DATASET=" + dataset_,
                                    "DEMIAN_STORE_DIR=" + (*dir_ / "shards"), "DEMIAN_MODEL=fake-vl",
                                    "DEMIAN_VLM_PORT=" + std::to_string(vlm.port), "DEMIAN_ARGS=" + args};
    if (!HostnameIsLoopback())
      env.push_back("DEMIAN_ENDPOINT=http://127.0.0.1:" + std::to_string(vlm.port) + "/v1");
    return env;
  }

  std::string SingleRun(const FakeVlm& vlm) {
    std::vector<std::string> args = {"annotate", dataset_, "--store", *dir_ / "single.duckdb", "--backend", "openai",
                                     "--endpoint", "http://127.0.0.1:" + std::to_string(vlm.port) + "/v1",
                                     "--model", "fake-vl", "-q"};
    for (const auto& f : CommonFlags("4")) args.push_back(f);
    auto r = RunDemian(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return *dir_ / "single.duckdb";
  }

  std::string Sbatch() const { return testing::SourceDir() + "/scripts/slurm/annotate.sbatch"; }
  std::string Shard(int i) const { return *dir_ / ("shards/shard-" + std::to_string(i) + ".duckdb"); }
  std::string JobLog(const std::string& job, int i) const {
    return *dir_ / ("demian-annotate-" + job + "_" + std::to_string(i) + ".log");
  }
  static std::string JobId(const std::string& sbatch_out) {
    // "Submitted batch job 12"
    auto at = sbatch_out.find_last_of(' ');
    std::string id = at == std::string::npos ? "" : sbatch_out.substr(at + 1);
    while (!id.empty() && (id.back() == '\n' || id.back() == '\r')) id.pop_back();
    return id;
  }

  nlohmann::json Merge(const std::string& out) {
    std::vector<std::string> args = {"merge", out};
    for (int i = 0; i < kShards; ++i) args.push_back(Shard(i));
    auto m = RunDemian(args);
    EXPECT_EQ(m.exit_code, 0) << m.err;
    for (int i = 0; i < kShards; ++i)
      EXPECT_NE(m.err.find("shard-" + std::to_string(i) + ".duckdb: "), std::string::npos) << m.err;
    return nlohmann::json::parse(m.out, nullptr, false);
  }

  std::unique_ptr<TempDir> dir_;
  std::string dataset_;
  std::unique_ptr<SlurmCluster> cluster_;
};

TEST_F(SlurmShards, ArrayOfFourMergedEqualsSingleProcessRun) {
  FakeVlm vlm;
  ASSERT_GT(vlm.port, 0);
  const StoreContent single = ReadContent(SingleRun(vlm));
  ASSERT_GE(single.segments.size(), static_cast<size_t>(kShards));
  ASSERT_EQ(single.annotation_rows, static_cast<int64_t>(single.segments.size()) * 4);

  auto r = cluster_->Run({"sbatch", "--array=0-3", "--wait", "--chdir=" + dir_->path().string(), Sbatch()},
                         JobEnv(vlm, "2"));
  const std::string job = JobId(r.out);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err << "\n" << testing::ReadFile(JobLog(job, 0)) << cluster_->LogTails();
  // Logs land where the README says: demian-annotate-<job>_<index>.log in the submit directory.
  int64_t shard_segments = 0;
  for (int i = 0; i < kShards; ++i) {
    std::string log = testing::ReadFile(JobLog(job, i));
    EXPECT_NE(log.find("shard " + std::to_string(i) + "/4"), std::string::npos) << log;
    EXPECT_NE(log.find("\"segments_shard\""), std::string::npos) << log;
    auto part = ReadContent(Shard(i));
    shard_segments += static_cast<int64_t>(part.segments.size());
  }
  EXPECT_EQ(shard_segments, static_cast<int64_t>(single.segments.size())) << "shards are disjoint";

  auto report = Merge(*dir_ / "merged.duckdb");
  ASSERT_TRUE(report.is_object());
  ASSERT_EQ(report["inputs"].size(), static_cast<size_t>(kShards));
  int64_t sum = 0;
  for (const auto& in : report["inputs"]) sum += in["annotations"].get<int64_t>();
  EXPECT_EQ(sum, single.annotation_rows);
  EXPECT_EQ(report["overlapping_annotations"].get<int64_t>(), 0);
  const StoreContent merged = ReadContent(*dir_ / "merged.duckdb");
  EXPECT_EQ(merged.segments, single.segments);
  EXPECT_EQ(merged.annotations, single.annotations);
  EXPECT_EQ(merged.annotation_rows, single.annotation_rows);
}

TEST_F(SlurmShards, CancelledTaskResubmittedAloneCompletesTheMerge) {
  // Slow replies and one request at a time, so a task is still running when it is cancelled.
  FakeVlm fast;
  ASSERT_GT(fast.port, 0);
  const StoreContent single = ReadContent(SingleRun(fast));
  FakeVlm vlm({"--delay-ms", "500"});
  ASSERT_GT(vlm.port, 0);

  // The victim is the shard with the most segments (ties: the lowest index): which shard a
  // segment falls in follows its id, which follows the sample's content.
  int victim = 0;
  {
    int most = -1;
    for (int i = 0; i < kShards; ++i) {
      int n = 0;
      for (const auto& [id, row] : single.segments) n += annotate::InShard(id, i, kShards) ? 1 : 0;
      if (n > most) {
        most = n;
        victim = i;
      }
    }
    ASSERT_GE(most, 1);
  }
  testing::Background array(cluster_->Env(
      {"sbatch", "--array=0-3", "--wait", "--chdir=" + dir_->path().string(), Sbatch()}, JobEnv(vlm, "1")));
  std::string first_line = array.ReadLine(30000);  // "Submitted batch job N"
  const std::string job = JobId(first_line);
  ASSERT_FALSE(job.empty()) << first_line << cluster_->LogTails();
  const std::string task = job + "_" + std::to_string(victim);
  // Cancel the task once it has opened its store (it is annotating), then let the rest finish.
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!fs::exists(Shard(victim)) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(fs::exists(Shard(victim))) << cluster_->LogTails();
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  ASSERT_EQ(cluster_->JobState(task), "RUNNING") << "task " << task << " finished before it could be cancelled";
  auto cancel = cluster_->Run({"scancel", task});
  ASSERT_EQ(cancel.exit_code, 0) << cancel.err;
  array.ReadLine(120000);  // EOF when sbatch --wait returns
  (void)array.Stop(0);
  // sbatch --wait's exit code for an array with a cancelled task depends on how the batch script
  // died (SIGTERM to bash or to demian), and the controller forgets finished jobs after
  // MinJobAge; slurmstepd's line in the task's own log is the record checked.
  EXPECT_NE(testing::ReadFile(JobLog(job, victim)).find("CANCELLED AT"), std::string::npos)
      << testing::ReadFile(JobLog(job, victim));

  // The cancelled shard is incomplete; the others are complete.
  const StoreContent partial = ReadContent(Shard(victim));
  int64_t victim_expected = 0;
  {
    // The victim's share of the single run: what the other shards do not hold.
    std::set<std::string> others;
    for (int i = 0; i < kShards; ++i)
      if (i != victim)
        for (const auto& [id, v] : ReadContent(Shard(i)).segments) others.insert(id);
    victim_expected = static_cast<int64_t>(single.segments.size() - others.size()) * 4;
  }
  ASSERT_GT(victim_expected, 0);
  EXPECT_LT(partial.annotation_rows, victim_expected) << "the task was cancelled mid-run";

  // Resubmit only that index (DEMIAN_SHARDS says N, as the array 1-1 cannot).
  auto env = JobEnv(fast, "2");
  env.push_back("DEMIAN_SHARDS=4");
  auto redo = cluster_->Run({"sbatch", "--array=" + std::to_string(victim), "--wait",
                             "--chdir=" + dir_->path().string(), Sbatch()},
                            env);
  const std::string redo_job = JobId(redo.out);
  ASSERT_EQ(redo.exit_code, 0) << redo.out << redo.err << testing::ReadFile(JobLog(redo_job, victim));
  // The rerun skipped what the cancelled task had committed.
  std::string log = testing::ReadFile(JobLog(redo_job, victim));
  nlohmann::json summary;
  {
    std::istringstream lines(log);
    std::string line;
    while (std::getline(lines, line))
      if (!line.empty() && line[0] == '{') summary = nlohmann::json::parse(line, nullptr, false);
  }
  ASSERT_TRUE(summary.is_object()) << log;
  EXPECT_EQ(summary["skipped"].get<int64_t>(), partial.annotation_rows);
  EXPECT_EQ(summary["planned"].get<int64_t>(), victim_expected - partial.annotation_rows);

  auto report = Merge(*dir_ / "merged.duckdb");
  ASSERT_TRUE(report.is_object());
  EXPECT_EQ(report["overlapping_annotations"].get<int64_t>(), 0) << "nothing duplicated";
  const StoreContent merged = ReadContent(*dir_ / "merged.duckdb");
  EXPECT_EQ(merged.segments, single.segments);
  EXPECT_EQ(merged.annotations, single.annotations) << "nothing lost";
  EXPECT_EQ(merged.annotation_rows, single.annotation_rows);
}

// Without a full 0..N-1 array the job script cannot know N and says so (no cluster needed: the
// script checks before running anything).
TEST(SlurmScript, SubsetArrayWithoutShardCountIsRefused) {
  TempDir dir("slurm-script");
  auto r = testing::Run({"env", "SLURM_ARRAY_TASK_ID=5", "SLURM_ARRAY_TASK_MIN=5", "SLURM_ARRAY_TASK_MAX=5",
                         "SLURM_ARRAY_TASK_COUNT=1", "DEMIAN_DATASET=" + (dir / "ds"), "DEMIAN_MODEL=m",
                         "DEMIAN_STORE_DIR=" + (dir / "shards"), "bash",
                         testing::SourceDir() + "/scripts/slurm/annotate.sbatch"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("DEMIAN_SHARDS"), std::string::npos) << r.err;
  auto no_dataset = testing::Run({"env", "-u", "DEMIAN_DATASET", "SLURM_ARRAY_TASK_ID=0", "bash",
                                  testing::SourceDir() + "/scripts/slurm/annotate.sbatch"});
  EXPECT_EQ(no_dataset.exit_code, 2);
  EXPECT_NE(no_dataset.err.find("DEMIAN_DATASET"), std::string::npos) << no_dataset.err;
}


// deploy/annotate-indexed-job.yaml parses as YAML (PyYAML, no kubectl) and is the indexed-Job
// equivalent of the Slurm array: one shard per completion index into its own store, against the
// VLM server of its own pod.
TEST(Deploy, KubernetesIndexedJobManifestShardsByCompletionIndex) {
  const std::string manifest = testing::SourceDir() + "/deploy/annotate-indexed-job.yaml";
  auto r = testing::Run({"python3", "-c",
                         "import json, sys, yaml\n"
                         "json.dump(list(yaml.safe_load_all(open(sys.argv[1]))), sys.stdout)",
                         manifest});
  if (r.exit_code != 0 && (r.err.find("No module named") != std::string::npos || r.err.find("cannot spawn") == 0))
    GTEST_SKIP() << "python3 with PyYAML (Debian python3-yaml) not installed";
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto docs = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_TRUE(docs.is_array() && docs.size() == 1) << r.out;
  const auto& job = docs[0];
  EXPECT_EQ(job["apiVersion"], "batch/v1");
  EXPECT_EQ(job["kind"], "Job");
  const auto& spec = job["spec"];
  EXPECT_EQ(spec["completionMode"], "Indexed");
  ASSERT_TRUE(spec["completions"].is_number_integer());
  const int n = spec["completions"].get<int>();
  EXPECT_EQ(spec["parallelism"].get<int>(), n);
  const auto& pod = spec["template"]["spec"];
  EXPECT_EQ(pod["restartPolicy"], "Never");
  // The VLM server is a native sidecar, so the pod completes when demian exits.
  ASSERT_TRUE(pod["initContainers"].is_array());
  EXPECT_EQ(pod["initContainers"][0]["restartPolicy"], "Always");
  const nlohmann::json* annotate = nullptr;
  for (const auto& c : pod["containers"])
    if (c["name"] == "annotate") annotate = &c;
  ASSERT_NE(annotate, nullptr);
  std::string shards;
  for (const auto& e : (*annotate)["env"])
    if (e["name"] == "DEMIAN_SHARDS") shards = e["value"].get<std::string>();
  EXPECT_EQ(shards, std::to_string(n)) << "DEMIAN_SHARDS must equal completions";
  std::string script;
  for (const auto& a : (*annotate)["args"]) script += a.get<std::string>();
  for (const char* want : {"--shard $JOB_COMPLETION_INDEX/$DEMIAN_SHARDS", "shard-$JOB_COMPLETION_INDEX.duckdb",
                           "--endpoint http://127.0.0.1:8000/v1", "pipefail"})
    EXPECT_NE(script.find(want), std::string::npos) << want << " in\n" << script;
  EXPECT_EQ(script.find("OPENAI_API_KEY="), std::string::npos) << "keys come from a Secret, not the manifest";
}

}  // namespace slurm_test
}  // namespace
}  // namespace demian
