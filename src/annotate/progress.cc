#include "annotate/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace demian::annotate {

Progress::Progress(bool enabled, std::string what)
    : enabled_(enabled), tty_(isatty(2) == 1), what_(std::move(what)),
      start_(std::chrono::steady_clock::now()), last_(start_) {}

void Progress::Update(const ProgressCounters& c, bool force) {
  if (!enabled_) return;
  std::lock_guard<std::mutex> lock(mu_);
  auto now = std::chrono::steady_clock::now();
  // Terminal: redraw at most 10 times a second. Files: one line every 10 seconds.
  auto period = tty_ ? std::chrono::milliseconds(100) : std::chrono::milliseconds(10000);
  if (!force && now - last_ < period) return;
  last_ = now;
  Print(c, false);
}

void Progress::Finish(const ProgressCounters& c) {
  if (!enabled_) return;
  std::lock_guard<std::mutex> lock(mu_);
  Print(c, true);
}

void Progress::Print(const ProgressCounters& c, bool final_line) {
  double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double rate = elapsed > 0 ? static_cast<double>(c.done) / elapsed : 0;
  // A total still growing (the job plans block by block) is extrapolated from the share of
  // episodes planned for the bar and the ETA, and printed as "planned so far+".
  const bool growing = c.episodes_total > 0 && c.episodes_seen < c.episodes_total;
  double total = static_cast<double>(c.total);
  if (growing && c.episodes_seen > 0)
    total = total * static_cast<double>(c.episodes_total) / static_cast<double>(c.episodes_seen);
  double eta = rate > 0 ? std::max(0.0, total - static_cast<double>(c.done)) / rate : 0;
  char line[256];
  double frac = total > 0 ? std::min(1.0, static_cast<double>(c.done) / total) : 1.0;
  const char* more = growing ? "+" : "";
  if (tty_) {
    const int width = 24;
    int filled = static_cast<int>(frac * width);
    std::string bar(static_cast<size_t>(filled), '#');
    bar.resize(width, '.');
    std::snprintf(line, sizeof line, "\r%s [%s] %lld/%lld%s %.1f/s ETA %.0fs tok %lld/%lld $%.4f fail %lld\033[K",
                  what_.c_str(), bar.c_str(), static_cast<long long>(c.done), static_cast<long long>(c.total), more,
                  rate, eta, static_cast<long long>(c.tokens_in), static_cast<long long>(c.tokens_out), c.dollars,
                  static_cast<long long>(c.failed));
    std::fputs(line, stderr);
    if (final_line) std::fputs("\n", stderr);
  } else {
    std::snprintf(line, sizeof line,
                  "%s: %lld/%lld%s (%.0f%%) %.1f/s ETA %.0fs tokens %lld in %lld out $%.4f failed %lld\n",
                  what_.c_str(), static_cast<long long>(c.done), static_cast<long long>(c.total), more, frac * 100,
                  rate, eta, static_cast<long long>(c.tokens_in), static_cast<long long>(c.tokens_out), c.dollars,
                  static_cast<long long>(c.failed));
    std::fputs(line, stderr);
  }
  std::fflush(stderr);
}

}  // namespace demian::annotate
