#include "serve/proxy_stats.h"

#include <algorithm>

#include "common/log.h"

namespace demian::serve {

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}
double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

}  // namespace

ProxyStats::~ProxyStats() { CloseMetrics(); }

Status ProxyStats::OpenMetrics(const std::string& path) {
  std::lock_guard lock(metrics_mu_);
  metrics_ = std::fopen(path.c_str(), "a");
  if (!metrics_) return Status::Io("cannot open metrics file " + path + " for appending");
  return Status::Ok();
}

void ProxyStats::CloseMetrics() {
  std::lock_guard lock(metrics_mu_);
  if (metrics_) {
    std::fclose(metrics_);
    metrics_ = nullptr;
  }
}

void ProxyStats::Count(Event event) {
  std::lock_guard lock(mu_);
  switch (event) {
    case Event::kConnection:
      ++connections_;
      break;
    case Event::kAsked:
      ++asked_;
      break;
    case Event::kAnswered:
      ++answered_;
      break;
    case Event::kAbstained:
      ++abstained_;
      break;
    case Event::kFailed:
      ++failed_;
      break;
    case Event::kTimedOut:
      ++timed_out_;
      break;
    case Event::kLate:
      ++late_;
      break;
    case Event::kUpstreamFailure:
      ++upstream_failures_;
      break;
    case Event::kBadRequest:
      ++bad_requests_;
      break;
  }
}

void ProxyStats::RecordOverhead(double us) {
  std::lock_guard lock(mu_);
  ++requests_;
  constexpr size_t kCap = 1 << 20;
  if (overhead_us_.size() < kCap) {
    overhead_us_.push_back(static_cast<float>(us));
  } else {
    overhead_us_[(requests_ * 2654435761u) % kCap] = static_cast<float>(us);
  }
}

void ProxyStats::WriteEpisode(const Episode& e, const std::string& reason) {
  nlohmann::json line = e.Metrics(reason, Clock::now());
  {
    std::lock_guard lock(mu_);
    ++episodes_;
    if (e.injected_step()) injected_steps_.push_back(static_cast<double>(*e.injected_step()));
    if (e.injected_wall_seconds()) injected_walls_.push_back(*e.injected_wall_seconds());
    if (e.first_latency_seconds()) latencies_.push_back(*e.first_latency_seconds());
  }
  spdlog::debug("episode {}/{} ended ({}): {} requests", line["connection"].get<int64_t>(),
                line["episode"].get<int64_t>(), reason, e.requests());
  std::lock_guard lock(metrics_mu_);
  if (metrics_) {
    std::string s = line.dump() + "\n";
    std::fwrite(s.data(), 1, s.size(), metrics_);
    std::fflush(metrics_);
  }
}

nlohmann::json ProxyStats::Summary(InjectionMode mode) const {
  std::lock_guard lock(mu_);
  std::vector<float> ov = overhead_us_;
  auto pct = [&](double q) -> double {
    if (ov.empty()) return 0;
    size_t k = static_cast<size_t>(q * (ov.size() - 1) + 0.5);
    std::nth_element(ov.begin(), ov.begin() + k, ov.end());
    return ov[k] / 1000.0;
  };
  nlohmann::json j;
  j["event"] = "summary";
  j["mode"] = ToString(mode);
  j["connections"] = connections_;
  j["episodes"] = episodes_;
  j["requests"] = requests_;
  j["instructor"] = {{"asked", asked_},   {"ok", answered_},       {"abstained", abstained_},
                     {"failed", failed_}, {"timeout", timed_out_}, {"late", late_}};
  j["injected_step"] = {
      {"n", injected_steps_.size()}, {"mean", Mean(injected_steps_)}, {"median", Median(injected_steps_)}};
  j["injected_wall_s"] = {
      {"n", injected_walls_.size()}, {"mean", Mean(injected_walls_)}, {"median", Median(injected_walls_)}};
  j["instructor_latency_s"] = {{"n", latencies_.size()}, {"mean", Mean(latencies_)}, {"median", Median(latencies_)}};
  j["upstream_failures"] = upstream_failures_;
  j["bad_requests"] = bad_requests_;
  double p50 = pct(0.5), p99 = pct(0.99);
  j["overhead_ms"] = {{"n", ov.size()}, {"p50", p50}, {"p99", p99}};
  return j;
}

}  // namespace demian::serve
