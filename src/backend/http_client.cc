// http_client.cc — see http_client.h. The I/O thread is the only thread touching curl handles,
// requests in flight and endpoint health; Post only appends to `incoming` under the mutex and
// wakes the multi handle (curl_multi_wakeup is documented as thread-safe).
#include "backend/http_client.h"

#include <curl/curl.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "backend/curl_loader.h"
#include "common/cpu_stages.h"
#include "common/log.h"

namespace demian::backend {

using Clock = std::chrono::steady_clock;

namespace {

std::string Excerpt(std::string_view s, size_t max = 200) {
  std::string out;
  for (char c : s.substr(0, max)) out += (c == '\n' || c == '\r' || c == '\t') ? ' ' : c;
  if (s.size() > max) out += "...";
  return out;
}

std::string RedactSecret(std::string s, const std::string& secret) {
  if (secret.empty()) return s;
  for (size_t p = s.find(secret); p != std::string::npos; p = s.find(secret, p)) {
    s.replace(p, secret.size(), "[redacted]");
  }
  return s;
}

std::string FormatSeconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", s);
  return buf;
}

struct Endpoint {
  std::string url;
  int in_flight = 0;
  int consecutive_failures = 0;
  Clock::time_point aside_until{};
  int64_t requests = 0, failures = 0, put_aside = 0;
};

// One Post: its body and callbacks, and the transfer in flight.
struct Request {
  std::string body;
  HttpCheck check;
  HttpDone done;
  int attempts = 0;  // HTTP requests made
  std::optional<Clock::time_point> first_send;
  CURL* easy = nullptr;
  curl_slist* headers = nullptr;
  size_t endpoint = 0;
  std::string response;
  bool too_big = false;
  size_t max_response = 0;
  char errbuf[CURL_ERROR_SIZE] = {0};
};

}  // namespace

struct HttpClient::Impl {
  HttpClientOptions opt;
  std::string auth_header;
  CURLM* multi = nullptr;
  std::thread io;
  std::thread::id io_id;

  // Shared with Post/Stats, under `mu`.
  mutable std::mutex mu;
  std::deque<std::unique_ptr<Request>> incoming;
  bool stop = false;
  HttpStats stats;

  // I/O thread only.
  std::vector<Endpoint> endpoints;
  std::multimap<Clock::time_point, std::unique_ptr<Request>> waiting;  // by not-before time
  std::map<CURL*, std::unique_ptr<Request>> running;
  std::mt19937_64 rng{std::random_device{}()};

  ~Impl() {
    if (multi) curl_multi_cleanup(multi);
  }

  std::string Redact(std::string s) const { return RedactSecret(std::move(s), opt.api_key); }

  void Loop() {
    ScopedCpu cpu(CpuStage::kHttp);  // the stages nested below (the callers' checks) are charged to themselves
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mu);
        auto now = Clock::now();
        while (!incoming.empty()) {
          waiting.emplace(now, std::move(incoming.front()));
          incoming.pop_front();
        }
        if (stop) break;
      }
      Dispatch();
      int timeout_ms = 1000;
      if (!waiting.empty() && static_cast<int>(running.size()) < opt.concurrency) {
        auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(waiting.begin()->first - Clock::now());
        timeout_ms = static_cast<int>(std::clamp<int64_t>(wait.count() + 1, 0, 1000));
      }
      curl_multi_poll(multi, nullptr, 0, timeout_ms, nullptr);
      int still_running = 0;
      curl_multi_perform(multi, &still_running);
      int left = 0;
      while (CURLMsg* m = curl_multi_info_read(multi, &left)) {
        if (m->msg != CURLMSG_DONE) continue;
        CURL* easy = m->easy_handle;
        CURLcode rc = m->data.result;
        curl_multi_remove_handle(multi, easy);
        auto it = running.find(easy);
        if (it == running.end()) {
          curl_easy_cleanup(easy);
          continue;
        }
        std::unique_ptr<Request> req = std::move(it->second);
        running.erase(it);
        OnTransferDone(std::move(req), rc);
      }
    }
    Cancel();
  }

  void Cancel() {
    std::vector<std::unique_ptr<Request>> all;
    for (auto& [easy, req] : running) {
      curl_multi_remove_handle(multi, easy);
      all.push_back(std::move(req));
    }
    running.clear();
    for (auto& [t, req] : waiting) all.push_back(std::move(req));
    waiting.clear();
    {
      std::lock_guard<std::mutex> lock(mu);
      for (auto& req : incoming) all.push_back(std::move(req));
      incoming.clear();
    }
    for (auto& req : all) {
      ReleaseTransfer(*req);
      Finish(std::move(req), Status::Unavailable("cancelled: client shut down"), /*cancelled=*/true);
    }
  }

  size_t PickEndpoint(Clock::time_point now) {
    size_t best = endpoints.size();
    for (size_t i = 0; i < endpoints.size(); ++i) {
      const Endpoint& e = endpoints[i];
      if (e.aside_until > now) continue;
      if (best == endpoints.size() || e.in_flight < endpoints[best].in_flight) best = i;
    }
    if (best != endpoints.size()) return best;
    best = 0;  // all put aside: the one back soonest
    for (size_t i = 1; i < endpoints.size(); ++i) {
      if (endpoints[i].aside_until < endpoints[best].aside_until) best = i;
    }
    return best;
  }

  void Dispatch() {
    auto now = Clock::now();
    while (!waiting.empty() && static_cast<int>(running.size()) < opt.concurrency && waiting.begin()->first <= now) {
      std::unique_ptr<Request> req = std::move(waiting.begin()->second);
      waiting.erase(waiting.begin());
      Start(std::move(req), now);
    }
  }

  static size_t OnWrite(char* data, size_t size, size_t n, void* user) {
    Request* req = static_cast<Request*>(user);
    size_t bytes = size * n;
    if (req->response.size() + bytes > req->max_response) {
      req->too_big = true;
      return 0;  // makes curl fail the transfer with CURLE_WRITE_ERROR
    }
    req->response.append(data, bytes);
    return bytes;
  }

  void Start(std::unique_ptr<Request> req, Clock::time_point now) {
    if (!req->first_send) req->first_send = now;
    req->endpoint = PickEndpoint(now);
    Endpoint& ep = endpoints[req->endpoint];
    req->response.clear();
    req->too_big = false;
    req->max_response = opt.max_response_bytes;
    req->errbuf[0] = 0;
    CURL* easy = curl_easy_init();
    if (!easy) {
      Finish(std::move(req), Status::Internal("libcurl could not create a handle"));
      return;
    }
    req->headers = curl_slist_append(nullptr, "Content-Type: application/json");
    req->headers = curl_slist_append(req->headers, "Accept: application/json");
    req->headers = curl_slist_append(req->headers, "Expect:");  // no 100-continue round trip
    if (!auth_header.empty()) req->headers = curl_slist_append(req->headers, auth_header.c_str());
    curl_easy_setopt(easy, CURLOPT_URL, ep.url.c_str());
    curl_easy_setopt(easy, CURLOPT_POST, 1L);
    curl_easy_setopt(easy, CURLOPT_POSTFIELDS, req->body.data());
    curl_easy_setopt(easy, CURLOPT_POSTFIELDSIZE_LARGE, static_cast<curl_off_t>(req->body.size()));
    curl_easy_setopt(easy, CURLOPT_HTTPHEADER, req->headers);
    curl_easy_setopt(easy, CURLOPT_WRITEFUNCTION, &Impl::OnWrite);
    curl_easy_setopt(easy, CURLOPT_WRITEDATA, req.get());
    curl_easy_setopt(easy, CURLOPT_ERRORBUFFER, req->errbuf);
    curl_easy_setopt(easy, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(easy, CURLOPT_CONNECTTIMEOUT_MS, static_cast<long>(opt.connect_timeout_s * 1000));
    curl_easy_setopt(easy, CURLOPT_TIMEOUT_MS, static_cast<long>(opt.timeout_s * 1000));
    curl_easy_setopt(easy, CURLOPT_ACCEPT_ENCODING, "");  // whatever curl can decode
    req->easy = easy;
    req->attempts++;
    ep.in_flight++;
    ep.requests++;
    if (curl_multi_add_handle(multi, easy) != CURLM_OK) {
      ep.in_flight--;
      ReleaseTransfer(*req);
      Finish(std::move(req), Status::Internal("libcurl refused a transfer"));
      return;
    }
    size_t index = req->endpoint;
    running.emplace(easy, std::move(req));
    std::lock_guard<std::mutex> lock(mu);
    stats.requests++;
    stats.max_in_flight = std::max(stats.max_in_flight, static_cast<int>(running.size()));
    PublishEndpointLocked(index);
  }

  // Copies endpoint i's counters into `stats` (caller holds `mu`).
  void PublishEndpointLocked(size_t i) {
    const Endpoint& e = endpoints[i];
    stats.endpoints[i] = {e.url, e.requests, e.failures, e.put_aside};
  }

  static void ReleaseTransfer(Request& req) {
    if (req.easy) curl_easy_cleanup(req.easy);
    req.easy = nullptr;
    if (req.headers) curl_slist_free_all(req.headers);
    req.headers = nullptr;
  }

  void EndpointResult(size_t i, bool failed, const std::string& error) {
    Endpoint& e = endpoints[i];
    if (!failed) {
      e.consecutive_failures = 0;
      return;
    }
    e.failures++;
    struct Publish {
      Impl* self;
      size_t i;
      ~Publish() {
        std::lock_guard<std::mutex> lock(self->mu);
        self->PublishEndpointLocked(i);
      }
    } publish{this, i};
    if (++e.consecutive_failures >= opt.endpoint_failure_limit && e.aside_until <= Clock::now()) {
      e.aside_until = Clock::now() + std::chrono::microseconds(static_cast<int64_t>(opt.endpoint_cooldown_s * 1e6));
      e.put_aside++;
      if (endpoints.size() > 1) {
        spdlog::warn("{}: endpoint {} put aside for {} s after {} consecutive failures: {}", opt.name, e.url,
                     FormatSeconds(opt.endpoint_cooldown_s), e.consecutive_failures, error);
      }
    }
  }

  void OnTransferDone(std::unique_ptr<Request> req, CURLcode rc) {
    Endpoint& ep = endpoints[req->endpoint];
    ep.in_flight--;
    long status = 0;
    curl_easy_getinfo(req->easy, CURLINFO_RESPONSE_CODE, &status);
    // 0 when the header is absent or unparsable (libcurl parses delta-seconds and HTTP dates).
    curl_off_t retry_after = 0;
    curl_easy_getinfo(req->easy, CURLINFO_RETRY_AFTER, &retry_after);
    std::string curl_error = req->errbuf[0] ? req->errbuf : curl_easy_strerror(rc);
    ReleaseTransfer(*req);

    if (req->too_big) {
      EndpointResult(req->endpoint, false, "");
      Finish(std::move(req), Status::Unavailable("response from " + ep.url + " larger than " +
                                                 std::to_string(opt.max_response_bytes) + " bytes"));
      return;
    }
    if (rc != CURLE_OK) {
      std::string what = rc == CURLE_OPERATION_TIMEDOUT ? "timed out" : "transfer failed";
      std::string err = "POST " + ep.url + " " + what + ": " + curl_error;
      EndpointResult(req->endpoint, true, err);
      Retry(std::move(req), Status::Unavailable(err), 0);
      return;
    }
    std::string body = std::move(req->response);
    if (status == 408 || status == 429 || status >= 500) {
      std::string err = "HTTP " + std::to_string(status) + " from " + ep.url + ": " + Redact(Excerpt(body));
      EndpointResult(req->endpoint, status >= 500, err);
      Retry(std::move(req), Status::Unavailable(err), retry_after);
      return;
    }
    EndpointResult(req->endpoint, false, "");
    if (status < 200 || status >= 300) {
      Finish(std::move(req), Status::InvalidArgument("HTTP " + std::to_string(status) + " from " + ep.url + ": " +
                                                     Redact(Excerpt(body))));
      return;
    }
    if (req->check) {
      Status verdict = req->check(body, ep.url);
      if (!verdict.ok()) {
        Retry(std::move(req), Status(verdict.code(), Redact(verdict.message())), 0);
        return;
      }
    }
    req->response = std::move(body);
    Finish(std::move(req), Status::Ok());
  }

  void Retry(std::unique_ptr<Request> req, const Status& error, curl_off_t retry_after) {
    if (req->attempts >= opt.max_attempts) {
      Finish(std::move(req),
             Status(error.code(), "gave up after " + std::to_string(req->attempts) + " attempts: " + error.message()));
      return;
    }
    double delay;
    if (retry_after > 0) {
      delay = std::min(static_cast<double>(retry_after), opt.retry_after_max_s);
    } else {
      double cap = std::min(opt.backoff_max_s, opt.backoff_base_s * std::ldexp(1.0, req->attempts - 1));
      delay = std::uniform_real_distribution<double>(0, std::max(cap, 0.0))(rng);
    }
    spdlog::debug("{}: retrying in {} s: {}", opt.name, FormatSeconds(delay), error.message());
    {
      std::lock_guard<std::mutex> lock(mu);
      stats.retries++;
    }
    auto when = Clock::now() + std::chrono::microseconds(static_cast<int64_t>(delay * 1e6));
    waiting.emplace(when, std::move(req));
  }

  // Answers the request; the request (and its callbacks) is freed before `done` returns.
  void Finish(std::unique_ptr<Request> req, Status status, bool cancelled = false) {
    HttpResult result;
    result.status = std::move(status);
    if (result.status.ok()) result.body = std::move(req->response);
    result.url = req->attempts > 0 ? endpoints[req->endpoint].url : "";
    result.attempts = req->attempts;
    result.first_send = req->first_send;
    result.cancelled = cancelled;
    HttpDone done = std::move(req->done);
    req.reset();
    if (done) done(std::move(result));
  }
};

HttpClient::HttpClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

HttpClient::~HttpClient() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->stop = true;
  }
  curl_multi_wakeup(impl_->multi);
  if (impl_->io.joinable()) impl_->io.join();
}

void HttpClient::Post(std::string body, HttpCheck check, HttpDone done) {
  auto req = std::make_unique<Request>();
  req->body = std::move(body);
  req->check = std::move(check);
  req->done = std::move(done);
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    if (impl_->stop) return;  // being destroyed: dropped (http_client.h)
    impl_->incoming.push_back(std::move(req));
  }
  curl_multi_wakeup(impl_->multi);
}

std::string HttpClient::Redact(std::string text) const { return impl_->Redact(std::move(text)); }

bool HttpClient::OnIoThread() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return std::this_thread::get_id() == impl_->io_id;
}

HttpStats HttpClient::Stats() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->stats;
}

const HttpClientOptions& HttpClient::options() const { return impl_->opt; }

Result<std::unique_ptr<HttpClient>> HttpClient::Make(const HttpClientOptions& options) {
  const std::string& name = options.name;
  if (options.urls.empty()) return Status::InvalidArgument(name + ": no endpoint given");
  for (const auto& url : options.urls) {
    if (url.rfind("http://", 0) != 0 && url.rfind("https://", 0) != 0) {
      return Status::InvalidArgument(name + ": endpoint '" + url + "' is not an http(s) URL");
    }
  }
  if (options.concurrency < 1) return Status::InvalidArgument(name + ": concurrency must be >= 1");
  if (options.max_attempts < 1) return Status::InvalidArgument(name + ": max attempts must be >= 1");
  if (options.timeout_s <= 0 || options.connect_timeout_s <= 0) {
    return Status::InvalidArgument(name + ": timeouts must be > 0");
  }

  DEMIAN_RETURN_IF_ERROR(CurlStatus());  // libcurl is loaded on first use (curl_loader.h)
  static std::once_flag curl_once;
  static CURLcode curl_init = CURLE_OK;
  std::call_once(curl_once, [] { curl_init = curl_global_init(CURL_GLOBAL_DEFAULT); });
  if (curl_init != CURLE_OK) return Status::Internal(name + ": curl_global_init failed");

  auto impl = std::make_unique<Impl>();
  impl->opt = options;
  if (impl->opt.endpoint_failure_limit < 1) impl->opt.endpoint_failure_limit = 1;
  for (const auto& url : options.urls) {
    Endpoint e;
    e.url = url;
    impl->endpoints.push_back(e);
    impl->stats.endpoints.push_back({url, 0, 0, 0});
  }
  if (!options.api_key.empty()) impl->auth_header = "Authorization: Bearer " + options.api_key;
  impl->multi = curl_multi_init();
  if (!impl->multi) return Status::Internal(name + ": curl_multi_init failed");
  curl_multi_setopt(impl->multi, CURLMOPT_MAXCONNECTS, static_cast<long>(options.concurrency * 2));
  Impl* raw = impl.get();
  std::unique_ptr<HttpClient> client(new HttpClient(std::move(impl)));
  raw->io = std::thread([raw] { raw->Loop(); });
  {
    std::lock_guard<std::mutex> lock(raw->mu);
    raw->io_id = raw->io.get_id();
  }
  return client;
}

}  // namespace demian::backend
