// progress.h — progress on stderr for long jobs: a live bar on a terminal (done/total, rate,
// ETA, tokens, cost so far), plain periodic lines otherwise (logs, CI, Slurm output files).
// Ownership: a Progress holds only its settings and timestamps; it writes to the process's
// stderr, which it does not own or close.
// Thread-safety: Update() may be called from any thread; output is serialised.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace demian::annotate {

struct ProgressCounters {
  int64_t done = 0;   // annotations completed this run (any status)
  int64_t total = 0;  // annotations planned this run so far (grows as the job plans block by block)
  // Episodes planned so far / in the dataset. While episodes_seen < episodes_total the total is
  // still growing: it is shown with a '+' and the bar and ETA go by the share of episodes
  // planned. 0/0 = the total is final.
  int64_t episodes_seen = 0, episodes_total = 0;
  int64_t failed = 0;
  int64_t tokens_in = 0, tokens_out = 0;
  double dollars = 0;
};

class Progress {
 public:
  // `enabled` false silences it (tests, --quiet). Whether stderr is a terminal decides the style.
  explicit Progress(bool enabled, std::string what = "annotate");
  void Update(const ProgressCounters& c, bool force = false);
  void Finish(const ProgressCounters& c);

 private:
  void Print(const ProgressCounters& c, bool final_line);
  bool enabled_;
  bool tty_;
  std::string what_;
  std::mutex mu_;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace demian::annotate
