#include "annotate/progress.h"

#include <unistd.h>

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
  double eta = rate > 0 ? static_cast<double>(c.total - c.done) / rate : 0;
  char line[256];
  double frac = c.total > 0 ? static_cast<double>(c.done) / static_cast<double>(c.total) : 1.0;
  if (tty_) {
    const int width = 24;
    int filled = static_cast<int>(frac * width);
    std::string bar(static_cast<size_t>(filled), '#');
    bar.resize(width, '.');
    std::snprintf(line, sizeof line, "\r%s [%s] %lld/%lld %.1f/s ETA %.0fs tok %lld/%lld $%.4f fail %lld\033[K",
                  what_.c_str(), bar.c_str(), static_cast<long long>(c.done), static_cast<long long>(c.total), rate,
                  eta, static_cast<long long>(c.tokens_in), static_cast<long long>(c.tokens_out), c.dollars,
                  static_cast<long long>(c.failed));
    std::fputs(line, stderr);
    if (final_line) std::fputs("\n", stderr);
  } else {
    std::snprintf(line, sizeof line, "%s: %lld/%lld (%.0f%%) %.1f/s ETA %.0fs tokens %lld in %lld out $%.4f failed %lld\n",
                  what_.c_str(), static_cast<long long>(c.done), static_cast<long long>(c.total), frac * 100, rate,
                  eta, static_cast<long long>(c.tokens_in), static_cast<long long>(c.tokens_out), c.dollars,
                  static_cast<long long>(c.failed));
    std::fputs(line, stderr);
  }
  std::fflush(stderr);
}

}  // namespace demian::annotate
