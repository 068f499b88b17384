// store_bench — CPU per row of the annotation store's write path (store::Store).
//
// Writes --rows segment rows and --rows annotation rows into a fresh store file, the way the job
// runner does: PutSegments once with every segment of the shard (and, for comparison, in
// batches), then PutAnnotations in the batch sizes the runner's writer thread commits (it takes
// whatever replies queued up while the previous commit ran: 1 row per commit against a slow
// server, hundreds per commit when the backend is fast). A last pass rewrites the same keys (a
// rerun with --retry-failed, or a replaced row) to time the update path of the upsert.
//
// Figures: CPU (user + sys of this process, all DuckDB threads included) and wall time per row,
// rows/s, and the store file size. Run: build/store_bench [--rows 100000] [--batches 1,16,256,4096]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "store/store.h"

using namespace demian;

namespace {

double CpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
}

struct Timer {
  double cpu0 = CpuSeconds();
  std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  void Report(const char* what, long rows) const {
    double cpu = CpuSeconds() - cpu0;
    double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("%-34s rows %7ld  CPU %8.1f us/row  wall %8.1f us/row  %9.0f rows/s (wall)\n", what, rows,
                cpu / rows * 1e6, wall / rows * 1e6, rows / wall);
    std::fflush(stdout);
  }
};

store::SegmentRow Segment(long i) {
  store::SegmentRow r;
  auto& s = r.segment;
  s.episode = i / 4;
  s.from = (i % 4) * 50;
  s.to = s.from + 50;
  s.id = "seg-" + std::to_string(i) + "-0123456789abcdef";
  s.task = "pick up the red cube and place it in the bowl";
  s.label = "grasp the cube";
  s.prev_label = "reach the cube";
  s.next_label = "lift the cube";
  s.primitive_index = static_cast<int>(i % 4);
  s.primitive_count = 4;
  s.strategy = segment::Strategy::kGripper;
  r.dataset_id = "0123456789abcdef";
  r.dataset_root = "/data/corpus/robocasa";
  return r;
}

store::AnnotationRow Annotation(long i, const char* status) {
  static const char* kAspects[] = {"physical_motion", "scene_composition", "arm_pose", "reasoning"};
  store::AnnotationRow a;
  a.segment_id = "seg-" + std::to_string(i / 4) + "-0123456789abcdef";
  a.aspect = kAspects[i % 4];
  a.status = status;
  a.text = "The gripper moves 0.12 m forward and 0.03 m down, then closes on the red cube.";
  a.backend = "kinematic";
  a.model = "demian-kinematic-1";
  a.prompt_hash = "h" + std::to_string(i % 4) + "0123456789abcdef";
  a.tokens_in = 0;
  a.tokens_out = 0;
  a.tokens_cached = 0;
  a.latency_ms = 0.05;
  a.attempts = 1;
  if (std::strcmp(status, "failed") == 0) a.error = "3 sentences > 2";
  return a;
}

}  // namespace

int main(int argc, char** argv) {
  long rows = 100000;
  std::string batches_arg = "1,16,256,4096";
  std::string dir = "";
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--rows")) rows = std::max(1L, std::atol(argv[i + 1]));
    if (!std::strcmp(argv[i], "--batches")) batches_arg = argv[i + 1];
    if (!std::strcmp(argv[i], "--dir")) dir = argv[i + 1];
  }
  std::vector<long> batches;
  std::stringstream ss(batches_arg);
  for (std::string t; std::getline(ss, t, ',');) batches.push_back(std::max(1L, std::atol(t.c_str())));
  namespace fs = std::filesystem;
  fs::path base = dir.empty() ? fs::temp_directory_path() / ("demian-store-bench-" + std::to_string(getpid())) : fs::path(dir);
  fs::create_directories(base);

  for (long batch : batches) {
    fs::path file = base / ("b" + std::to_string(batch) + ".duckdb");
    fs::remove(file);
    fs::remove(file.string() + ".wal");
    Timer open_t;
    auto st = store::Store::Open(file.string());
    if (!st.ok()) return std::fprintf(stderr, "%s\n", st.status().ToString().c_str()), 1;
    open_t.Report("open (create)", 1);
    // Segments: one call per shard (what RunAnnotateJob does), only in the first configuration.
    long n = batch == 1 ? std::min(rows, 5000L) : rows;  // one commit per row: fewer rows, same per-row figure
    {
      std::vector<store::SegmentRow> segs;
      for (long i = 0; i < n / 4; ++i) segs.push_back(Segment(i));
      Timer t;
      Status s = st->PutSegments(segs);
      if (!s.ok()) return std::fprintf(stderr, "%s\n", s.ToString().c_str()), 1;
      t.Report("PutSegments (one call)", static_cast<long>(segs.size()));
    }
    for (const char* status : {"failed", "ok"}) {
      Timer t;
      std::vector<store::AnnotationRow> b;
      for (long i = 0; i < n; ++i) {
        b.push_back(Annotation(i, status));
        if (static_cast<long>(b.size()) == batch || i + 1 == n) {
          Status s = st->PutAnnotations(b);
          if (!s.ok()) return std::fprintf(stderr, "%s\n", s.ToString().c_str()), 1;
          b.clear();
        }
      }
      char what[80];
      std::snprintf(what, sizeof what, "PutAnnotations batch %ld (%s)", batch,
                    status[0] == 'f' ? "new keys" : "replace");
      t.Report(what, n);
    }
    auto anns = st->Annotations();
    if (!anns.ok() || static_cast<long>(anns->size()) != n) {
      std::fprintf(stderr, "store holds %zu annotations, expected %ld\n", anns.ok() ? anns->size() : 0, n);
      return 1;
    }
    std::printf("%-34s %.1f MB\n", "store file", fs::file_size(file) / 1e6);
  }
  fs::remove_all(base);
  return 0;
}
