// frames_bench — how fast DeMiAn samples frames for annotation, next to the ffmpeg CLI.
//
// For every episode of a dataset (default: the gr00t fixture) it samples --count frames spread
// uniformly over the episode (what `demian annotate` does per segment) and reports sampled
// frames per second, frames decoded per frame returned, and peak RSS (getrusage ru_maxrss). It
// then times the ffmpeg CLI decoding the same frames (one `ffmpeg -vf select=...` run per
// episode) and prints the ratio. Finally it splits each episode into --segments contiguous
// segments and compares SampleEpisode (all segments in one pass) with one SampleFrames call per
// segment.
//
//   frames_bench [--dataset DIR | --mp4 A.mp4,B.mp4] [--camera KEY] [--count 10] [--segments 4]
//                [--repeat 3] [--no-ffmpeg]
#include <CLI/CLI.hpp>

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <spawn.h>
#include <unistd.h>
#include <sstream>
#include <string>
#include <vector>

#include "common/paths.h"
#include "dataset/dataset.h"
#include "video/frames.h"
#include "video/reader.h"

extern char** environ;

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

long PeakRssKb(int who) {
  rusage u{};
  getrusage(who, &u);
  return u.ru_maxrss;
}

// User + system CPU seconds used so far by this process (RUSAGE_SELF) or its waited-for
// children (RUSAGE_CHILDREN): on a shared machine CPU time is steadier than wall time.
double CpuSeconds(int who) {
  rusage u{};
  getrusage(who, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + (u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e6;
}

// Runs argv with stdout/stderr to /dev/null; returns the exit code.
int Spawn(const std::vector<std::string>& argv) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid;
  int rc = posix_spawnp(&pid, args[0], &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) return -1;
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Peak RSS of an ffmpeg run in KB, measured by GNU time (ru_maxrss of our own children would
// include this process's size: a spawned child inherits the parent's high-water mark at exec).
// -1 when /usr/bin/time is not installed.
long FfmpegPeakKb(const std::vector<std::string>& ffmpeg_argv) {
  if (access("/usr/bin/time", X_OK) != 0) return -1;
  char path[] = "/tmp/frames_bench_rss_XXXXXX";
  int fd = mkstemp(path);
  if (fd < 0) return -1;
  close(fd);
  std::vector<std::string> argv = {"/usr/bin/time", "-f", "%M", "-o", path};
  argv.insert(argv.end(), ffmpeg_argv.begin(), ffmpeg_argv.end());
  long kb = -1;
  if (Spawn(argv) == 0) {
    if (FILE* f = std::fopen(path, "r")) {
      if (std::fscanf(f, "%ld", &kb) != 1) kb = -1;
      std::fclose(f);
    }
  }
  unlink(path);
  return kb;
}

struct Episode {
  demian::dataset::VideoSource src;
  int64_t index = 0;
};

std::string DefaultDataset() {
  const char* env = std::getenv("DEMIAN_FIXTURES");
  std::string root = env ? env : demian::DataDir() + "/../shared/fixtures";
  return root + "/lerobot/gr00t_pick_v20";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Frame sampling throughput and memory, next to the ffmpeg CLI", "frames_bench"};
  std::string dataset_path, mp4_list, camera;
  int count = 10, segments = 4, repeat = 3;
  bool no_ffmpeg = false;
  app.add_option("--dataset", dataset_path, "Dataset directory (default: the gr00t fixture)");
  app.add_option("--mp4", mp4_list, "Comma-separated mp4 files instead of a dataset (one episode each)");
  app.add_option("--camera", camera, "Camera key (default: the first present camera)");
  app.add_option("--count", count, "Frames per episode")->check(CLI::Range(1, 1000));
  app.add_option("--segments", segments, "Segments per episode for the SampleEpisode comparison")->check(CLI::Range(1, 100));
  app.add_option("--repeat", repeat, "Repetitions (the best is reported)")->check(CLI::Range(1, 100));
  app.add_flag("--no-ffmpeg", no_ffmpeg, "Skip the ffmpeg CLI comparison");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  std::vector<Episode> episodes;
  if (!mp4_list.empty()) {
    std::stringstream ss(mp4_list);
    std::string path;
    while (std::getline(ss, path, ',')) {
      auto r = demian::video::VideoReader::Open(path);
      if (!r.ok()) {
        std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
        return 1;
      }
      Episode e;
      e.index = static_cast<int64_t>(episodes.size());
      e.src.path = path;
      e.src.fps = (*r)->info().fps;
      e.src.frames = (*r)->info().frames;
      episodes.push_back(e);
    }
  } else {
    if (dataset_path.empty()) dataset_path = DefaultDataset();
    auto ds = demian::dataset::Dataset::Open(dataset_path);
    if (!ds.ok()) {
      std::fprintf(stderr, "%s\n", ds.status().ToString().c_str());
      return 1;
    }
    if (camera.empty())
      for (const auto& c : (*ds)->info().cameras)
        if (c.present) {
          camera = c.key;
          break;
        }
    for (const auto& ep : (*ds)->episodes()) {
      auto src = (*ds)->Video(ep.index, camera);
      if (!src.ok()) {
        std::fprintf(stderr, "%s\n", src.status().ToString().c_str());
        return 1;
      }
      episodes.push_back({*src, ep.index});
    }
  }
  if (episodes.empty()) {
    std::fprintf(stderr, "no episodes\n");
    return 1;
  }
  int64_t total_frames = 0;
  for (const auto& e : episodes) total_frames += e.src.frames;
  std::printf("source: %s (%zu episodes, %lld frames in the streams, camera %s)\n",
              mp4_list.empty() ? dataset_path.c_str() : "mp4 list", episodes.size(),
              static_cast<long long>(total_frames), camera.empty() ? "-" : camera.c_str());

  // 1. DeMiAn: one reader per episode, --count uniform frames.
  double best = 1e300, best_cpu = 1e300;
  int64_t sampled = 0, decoded = 0;
  for (int r = 0; r < repeat; ++r) {
    sampled = decoded = 0;
    auto t0 = Clock::now();
    double c0 = CpuSeconds(RUSAGE_SELF);
    for (const auto& e : episodes) {
      demian::video::ReaderOptions ro;
      ro.fps = e.src.fps;
      ro.offset_seconds = e.src.from_timestamp;
      auto reader = demian::video::VideoReader::Open(e.src.path, ro);
      if (!reader.ok()) {
        std::fprintf(stderr, "%s\n", reader.status().ToString().c_str());
        return 1;
      }
      auto frames = (*reader)->Frames(demian::video::UniformIndices(0, e.src.frames, count));
      if (!frames.ok()) {
        std::fprintf(stderr, "%s\n", frames.status().ToString().c_str());
        return 1;
      }
      sampled += static_cast<int64_t>(frames->size());
      decoded += (*reader)->stats().frames_decoded;
    }
    best = std::min(best, Seconds(t0, Clock::now()));
    best_cpu = std::min(best_cpu, CpuSeconds(RUSAGE_SELF) - c0);
  }
  long our_rss = PeakRssKb(RUSAGE_SELF);
  std::printf("demian  SampleFrames: %lld frames in %.3f s = %.1f frames/s; decoded %lld (%.1f per frame returned, "
              "%.0f%% of the streams); CPU %.3f s = %.1f frames/CPU-s; peak RSS %.1f MB\n",
              static_cast<long long>(sampled), best, sampled / best, static_cast<long long>(decoded),
              double(decoded) / sampled, 100.0 * decoded / total_frames, best_cpu, sampled / best_cpu,
              our_rss / 1024.0);

  // 2. The ffmpeg CLI selecting the same frames, one run per episode.
  if (!no_ffmpeg) {
    double ff_best = 1e300, ff_cpu = 1e300;
    long ff_rss = -1;
    auto ffmpeg_argv = [&](const Episode& e) {
      std::string select;
      int64_t first = std::llround(e.src.from_timestamp * e.src.fps);
      for (int64_t i : demian::video::UniformIndices(0, e.src.frames, count))
        select += (select.empty() ? "" : "+") + std::string("eq(n\\,") + std::to_string(first + i) + ")";
      return std::vector<std::string>{"ffmpeg", "-v", "error", "-nostdin", "-i", e.src.path, "-vf", "select=" + select,
                                      "-vsync", "0", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"};
    };
    for (const auto& e : episodes) ff_rss = std::max(ff_rss, FfmpegPeakKb(ffmpeg_argv(e)));
    for (int r = 0; r < repeat; ++r) {
      auto t0 = Clock::now();
      double c0 = CpuSeconds(RUSAGE_CHILDREN);
      for (const auto& e : episodes) {
        int rc = Spawn(ffmpeg_argv(e));
        if (rc != 0) {
          std::fprintf(stderr, "ffmpeg failed (exit %d) on %s\n", rc, e.src.path.c_str());
          return 1;
        }
      }
      ff_best = std::min(ff_best, Seconds(t0, Clock::now()));
      ff_cpu = std::min(ff_cpu, CpuSeconds(RUSAGE_CHILDREN) - c0);
    }
    std::printf("ffmpeg  select=...  : %lld frames in %.3f s = %.1f frames/s; CPU %.3f s = %.1f frames/CPU-s; "
                "peak RSS %.1f MB (largest run)\n",
                static_cast<long long>(sampled), ff_best, sampled / ff_best, ff_cpu, sampled / ff_cpu,
                ff_rss / 1024.0);
    std::printf("ratio   demian/ffmpeg: %.2fx wall, %.2fx CPU\n", ff_best / best, ff_cpu / best_cpu);
  }

  // 3. Several contiguous segments of one episode: one pass vs one call per segment.
  double one_pass = 1e300, per_call = 1e300, one_pass_cpu = 1e300, per_call_cpu = 1e300;
  int64_t seg_frames = 0;
  for (int r = 0; r < repeat; ++r) {
    auto t0 = Clock::now();
    double c0 = CpuSeconds(RUSAGE_SELF);
    seg_frames = 0;
    for (const auto& e : episodes) {
      std::vector<std::vector<int64_t>> lists;
      for (int s = 0; s < segments; ++s)
        lists.push_back(demian::video::UniformIndices(e.src.frames * s / segments, e.src.frames * (s + 1) / segments, count));
      auto frames = demian::video::SampleEpisode(e.src, lists);
      if (!frames.ok()) {
        std::fprintf(stderr, "%s\n", frames.status().ToString().c_str());
        return 1;
      }
      for (const auto& l : *frames) seg_frames += static_cast<int64_t>(l.size());
    }
    auto t1 = Clock::now();
    double c1 = CpuSeconds(RUSAGE_SELF);
    for (const auto& e : episodes) {
      for (int s = 0; s < segments; ++s) {
        auto frames = demian::video::SampleFrames(
            e.src, demian::video::UniformIndices(e.src.frames * s / segments, e.src.frames * (s + 1) / segments, count));
        if (!frames.ok()) {
          std::fprintf(stderr, "%s\n", frames.status().ToString().c_str());
          return 1;
        }
      }
    }
    auto t2 = Clock::now();
    double c2 = CpuSeconds(RUSAGE_SELF);
    one_pass = std::min(one_pass, Seconds(t0, t1));
    per_call = std::min(per_call, Seconds(t1, t2));
    one_pass_cpu = std::min(one_pass_cpu, c1 - c0);
    per_call_cpu = std::min(per_call_cpu, c2 - c1);
  }
  std::printf("segments x%d: SampleEpisode %lld frames in %.3f s (CPU %.3f s) = %.1f frames/CPU-s; per-segment "
              "SampleFrames %.3f s (CPU %.3f s) = %.1f frames/CPU-s; one pass is %.2fx (wall) %.2fx (CPU) faster\n",
              segments, static_cast<long long>(seg_frames), one_pass, one_pass_cpu, seg_frames / one_pass_cpu,
              per_call, per_call_cpu, seg_frames / per_call_cpu, per_call / one_pass, per_call_cpu / one_pass_cpu);
  std::printf("peak RSS (this process, all phases): %.1f MB\n", PeakRssKb(RUSAGE_SELF) / 1024.0);
  return 0;
}
