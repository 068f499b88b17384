// openai.cc — see openai.h. The I/O thread is the only thread touching curl handles, jobs in
// flight and endpoint health; Submit only appends to `incoming_` under the mutex and wakes the
// multi handle (curl_multi_wakeup is documented as thread-safe).
#include "backend/openai.h"

#include <curl/curl.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <thread>

#include "backend/curl_loader.h"
#include "backend/openai_request.h"
#include "backend/reply.h"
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

std::string Redact(std::string s, const std::string& secret) {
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
  std::string url;  // <base>/chat/completions
  int in_flight = 0;
  int consecutive_failures = 0;
  Clock::time_point aside_until{};
  int64_t requests = 0, failures = 0, put_aside = 0;
};

}  // namespace

struct Job {
  ChatPrompt prompt;
  std::function<void(AnnotationReply)> done;
  std::vector<ChatCorrection> corrections;
  std::string body;
  int body_attempts = 0;  // HTTP requests made with the current body
  int attempts = 0;       // HTTP requests made in total
  bool started = false;
  Clock::time_point first_send{};
  std::map<std::string, std::string> texts;  // valid texts so far
  int64_t tokens_in = 0, tokens_out = 0;
  std::optional<int64_t> tokens_cached;
  // The transfer in flight:
  CURL* easy = nullptr;
  curl_slist* headers = nullptr;
  size_t endpoint = 0;
  std::string response;
  bool too_big = false;
  size_t max_response = 0;
  char errbuf[CURL_ERROR_SIZE] = {0};
};

struct OpenAiBackend::Impl {
  OpenAiOptions opt;
  ChatOptions chat;
  std::string api_key;
  std::string auth_header;
  CURLM* multi = nullptr;
  std::thread io;
  std::thread::id io_id;

  // Shared with Submit/Drain/Stats, under `mu`.
  mutable std::mutex mu;
  std::condition_variable cv;  // outstanding decreased
  std::deque<std::unique_ptr<Job>> incoming;
  size_t outstanding = 0;
  bool stop = false;
  OpenAiStats stats;

  // Frames -> data URLs, remembered for the last few frame sets (the aspect calls of a segment
  // share one frames_jpeg vector): base64 once per segment instead of once per call.
  std::mutex cache_mu;
  struct CacheEntry {
    std::weak_ptr<const std::vector<std::string>> frames;
    std::shared_ptr<const std::vector<std::string>> urls;
  };
  std::deque<CacheEntry> url_cache;

  // I/O thread only.
  std::vector<Endpoint> endpoints;
  std::multimap<Clock::time_point, std::unique_ptr<Job>> waiting;  // by not-before time
  std::map<CURL*, std::unique_ptr<Job>> running;
  std::mt19937_64 rng{std::random_device{}()};

  ~Impl() {
    if (multi) curl_multi_cleanup(multi);
  }

  std::shared_ptr<const std::vector<std::string>> DataUrls(
      const std::shared_ptr<const std::vector<std::string>>& frames) {
    if (!frames) return std::make_shared<const std::vector<std::string>>();
    std::lock_guard<std::mutex> lock(cache_mu);
    for (const auto& e : url_cache) {
      if (!e.frames.owner_before(frames) && !frames.owner_before(e.frames) && !e.frames.expired()) return e.urls;
    }
    auto urls = std::make_shared<std::vector<std::string>>();
    urls->reserve(frames->size());
    for (const auto& jpeg : *frames) urls->push_back(JpegDataUrl(jpeg));
    url_cache.push_front({frames, urls});
    if (url_cache.size() > 8) url_cache.pop_back();
    return urls;
  }

  // --- I/O thread ---------------------------------------------------------------------------

  void Loop() {
    ScopedCpu cpu(CpuStage::kHttp);  // the stages nested below are charged to themselves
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
        std::unique_ptr<Job> job = std::move(it->second);
        running.erase(it);
        OnTransferDone(std::move(job), rc);
      }
    }
    Cancel();
  }

  void Cancel() {
    std::vector<std::unique_ptr<Job>> all;
    for (auto& [easy, job] : running) {
      curl_multi_remove_handle(multi, easy);
      all.push_back(std::move(job));
    }
    running.clear();
    for (auto& [t, job] : waiting) all.push_back(std::move(job));
    waiting.clear();
    {
      std::lock_guard<std::mutex> lock(mu);
      for (auto& job : incoming) all.push_back(std::move(job));
      incoming.clear();
    }
    for (auto& job : all) {
      ReleaseTransfer(*job);
      Finish(std::move(job), "cancelled: backend shut down");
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
    while (!waiting.empty() && static_cast<int>(running.size()) < opt.concurrency &&
           waiting.begin()->first <= now) {
      std::unique_ptr<Job> job = std::move(waiting.begin()->second);
      waiting.erase(waiting.begin());
      Start(std::move(job), now);
    }
  }

  static size_t OnWrite(char* data, size_t size, size_t n, void* user) {
    Job* job = static_cast<Job*>(user);
    size_t bytes = size * n;
    if (job->response.size() + bytes > job->max_response) {
      job->too_big = true;
      return 0;  // makes curl fail the transfer with CURLE_WRITE_ERROR
    }
    job->response.append(data, bytes);
    return bytes;
  }

  void Start(std::unique_ptr<Job> job, Clock::time_point now) {
    if (!job->started) {
      job->started = true;
      job->first_send = now;
    }
    if (job->body.empty()) {
      ScopedCpu cpu(CpuStage::kRequest);
      job->body = BuildChatBody(job->prompt, chat, job->corrections);
    }
    job->endpoint = PickEndpoint(now);
    Endpoint& ep = endpoints[job->endpoint];
    job->response.clear();
    job->too_big = false;
    job->max_response = opt.max_response_bytes;
    job->errbuf[0] = 0;
    CURL* easy = curl_easy_init();
    if (!easy) {
      Finish(std::move(job), "libcurl could not create a handle");
      return;
    }
    job->headers = curl_slist_append(nullptr, "Content-Type: application/json");
    job->headers = curl_slist_append(job->headers, "Accept: application/json");
    job->headers = curl_slist_append(job->headers, "Expect:");  // no 100-continue round trip
    if (!auth_header.empty()) job->headers = curl_slist_append(job->headers, auth_header.c_str());
    curl_easy_setopt(easy, CURLOPT_URL, ep.url.c_str());
    curl_easy_setopt(easy, CURLOPT_POST, 1L);
    curl_easy_setopt(easy, CURLOPT_POSTFIELDS, job->body.data());
    curl_easy_setopt(easy, CURLOPT_POSTFIELDSIZE_LARGE, static_cast<curl_off_t>(job->body.size()));
    curl_easy_setopt(easy, CURLOPT_HTTPHEADER, job->headers);
    curl_easy_setopt(easy, CURLOPT_WRITEFUNCTION, &Impl::OnWrite);
    curl_easy_setopt(easy, CURLOPT_WRITEDATA, job.get());
    curl_easy_setopt(easy, CURLOPT_ERRORBUFFER, job->errbuf);
    curl_easy_setopt(easy, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(easy, CURLOPT_CONNECTTIMEOUT_MS, static_cast<long>(opt.connect_timeout_s * 1000));
    curl_easy_setopt(easy, CURLOPT_TIMEOUT_MS, static_cast<long>(opt.timeout_s * 1000));
    curl_easy_setopt(easy, CURLOPT_ACCEPT_ENCODING, "");  // whatever curl can decode
    job->easy = easy;
    job->body_attempts++;
    job->attempts++;
    ep.in_flight++;
    ep.requests++;
    if (curl_multi_add_handle(multi, easy) != CURLM_OK) {
      ep.in_flight--;
      ReleaseTransfer(*job);
      Finish(std::move(job), "libcurl refused a transfer");
      return;
    }
    size_t index = job->endpoint;
    running.emplace(easy, std::move(job));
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

  static void ReleaseTransfer(Job& job) {
    if (job.easy) curl_easy_cleanup(job.easy);
    job.easy = nullptr;
    if (job.headers) curl_slist_free_all(job.headers);
    job.headers = nullptr;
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
        spdlog::warn("openai: endpoint {} put aside for {} s after {} consecutive failures: {}", e.url,
                     FormatSeconds(opt.endpoint_cooldown_s), e.consecutive_failures, error);
      }
    }
  }

  void OnTransferDone(std::unique_ptr<Job> job, CURLcode rc) {
    Endpoint& ep = endpoints[job->endpoint];
    ep.in_flight--;
    long status = 0;
    curl_easy_getinfo(job->easy, CURLINFO_RESPONSE_CODE, &status);
    // 0 when the header is absent or unparsable (libcurl parses delta-seconds and HTTP dates).
    curl_off_t retry_after = 0;
    curl_easy_getinfo(job->easy, CURLINFO_RETRY_AFTER, &retry_after);
    std::string curl_error = job->errbuf[0] ? job->errbuf : curl_easy_strerror(rc);
    ReleaseTransfer(*job);

    if (job->too_big) {
      EndpointResult(job->endpoint, false, "");
      Finish(std::move(job), "response from " + ep.url + " larger than " +
                                 std::to_string(opt.max_response_bytes) + " bytes");
      return;
    }
    if (rc != CURLE_OK) {
      std::string what = rc == CURLE_OPERATION_TIMEDOUT ? "timed out" : "transfer failed";
      std::string err = "POST " + ep.url + " " + what + ": " + curl_error;
      EndpointResult(job->endpoint, true, err);
      Retry(std::move(job), err, 0);
      return;
    }
    std::string body = std::move(job->response);
    if (status == 408 || status == 429 || status >= 500) {
      std::string err = "HTTP " + std::to_string(status) + " from " + ep.url + ": " + Redact(Excerpt(body), api_key);
      EndpointResult(job->endpoint, status >= 500, err);
      Retry(std::move(job), err, retry_after);
      return;
    }
    EndpointResult(job->endpoint, false, "");
    if (status < 200 || status >= 300) {
      Finish(std::move(job), "HTTP " + std::to_string(status) + " from " + ep.url + ": " + Redact(Excerpt(body), api_key));
      return;
    }
    std::optional<ScopedCpu> validate_cpu(std::in_place, CpuStage::kValidate);
    Result<Completion> completion = ParseCompletion(body);
    if (!completion.ok()) {
      validate_cpu.reset();
      Retry(std::move(job), "bad reply from " + ep.url + ": " + Redact(completion.status().message(), api_key), 0);
      return;
    }
    const Usage& u = completion->usage;
    job->tokens_in += u.prompt_tokens.value_or(0);
    job->tokens_out += u.completion_tokens.value_or(0);
    if (u.cached_tokens) job->tokens_cached = job->tokens_cached.value_or(0) + *u.cached_tokens;

    ContentCheck check = ValidateContent(completion->content, job->prompt.aspects, job->prompt.max_sentences);
    validate_cpu.reset();
    if (check.empty) {
      std::string why = "empty reply from " + ep.url;
      if (completion->finish_reason == "length") {
        why += " (finish_reason=length: the model spent max_tokens=" + std::to_string(opt.max_tokens) +
               " before answering; try --no-thinking or more max tokens)";
      }
      Retry(std::move(job), why, 0);
      return;
    }
    for (auto& [aspect, text] : check.texts) job->texts.emplace(aspect, text);  // first valid wins
    bool all_valid = std::all_of(job->prompt.aspects.begin(), job->prompt.aspects.end(),
                                 [&](const std::string& a) { return job->texts.count(a) > 0; });
    if (all_valid) {
      Finish(std::move(job), "");
      return;
    }
    if (job->corrections.empty()) {
      // The invalid reply goes back as the assistant turn; bounded, it is untrusted.
      job->corrections.push_back({completion->content.substr(0, 8192),
                                  CorrectionText(check, job->prompt.aspects, job->prompt.max_sentences)});
      job->body.clear();
      job->body_attempts = 0;
      {
        std::lock_guard<std::mutex> lock(mu);
        stats.corrections++;
      }
      waiting.emplace(Clock::now(), std::move(job));
      return;
    }
    std::map<std::string, std::string> errors;
    for (const auto& a : job->prompt.aspects) {
      if (!job->texts.count(a)) {
        auto e = check.errors.find(a);
        errors[a] = "invalid after a corrective retry: " + Redact(e != check.errors.end() ? e->second : check.reason, api_key);
      }
    }
    Finish(std::move(job), "", errors);
  }

  void Retry(std::unique_ptr<Job> job, const std::string& error, curl_off_t retry_after) {
    if (job->body_attempts >= opt.max_attempts) {
      Finish(std::move(job), "gave up after " + std::to_string(job->body_attempts) + " attempts: " + error);
      return;
    }
    double delay;
    if (retry_after > 0) {
      delay = std::min(static_cast<double>(retry_after), opt.retry_after_max_s);
    } else {
      double cap = std::min(opt.backoff_max_s, opt.backoff_base_s * std::ldexp(1.0, job->body_attempts - 1));
      delay = std::uniform_real_distribution<double>(0, std::max(cap, 0.0))(rng);
    }
    spdlog::debug("openai: retrying in {} s: {}", FormatSeconds(delay), error);
    {
      std::lock_guard<std::mutex> lock(mu);
      stats.retries++;
    }
    auto when = Clock::now() + std::chrono::microseconds(static_cast<int64_t>(delay * 1e6));
    waiting.emplace(when, std::move(job));
  }

  // Answers the job: `error` non-empty fails every aspect without a valid text; `errors` gives
  // per-aspect reasons instead.
  void Finish(std::unique_ptr<Job> job, const std::string& error,
              const std::map<std::string, std::string>& errors = {}) {
    AnnotationReply reply;
    reply.tokens_in = job->tokens_in;
    reply.tokens_out = job->tokens_out;
    reply.tokens_cached = job->tokens_cached;
    reply.attempts = job->attempts;
    reply.model = opt.model;
    reply.latency_ms = job->started
                           ? std::chrono::duration<double, std::milli>(Clock::now() - job->first_send).count()
                           : 0;
    for (const auto& a : job->prompt.aspects) {
      AspectResult r;
      auto t = job->texts.find(a);
      if (t != job->texts.end()) {
        r.status = AnnotationStatus::kOk;
        r.text = t->second;
      } else {
        r.status = AnnotationStatus::kFailed;
        auto e = errors.find(a);
        r.error = e != errors.end() ? e->second : (error.empty() ? "no valid answer" : error);
      }
      reply.results[a] = std::move(r);
    }
    auto done = std::move(job->done);
    job.reset();
    if (done) done(std::move(reply));
    std::lock_guard<std::mutex> lock(mu);
    outstanding--;
    cv.notify_all();
  }
};

OpenAiBackend::OpenAiBackend(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

OpenAiBackend::~OpenAiBackend() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->stop = true;
  }
  curl_multi_wakeup(impl_->multi);
  if (impl_->io.joinable()) impl_->io.join();
}

std::string OpenAiBackend::model() const { return impl_->opt.model; }

void OpenAiBackend::Submit(AnnotationRequest request, std::function<void(AnnotationReply)> done) {
  auto job = std::make_unique<Job>();
  {
    ScopedCpu cpu(CpuStage::kRequest);
    job->prompt = MakeChatPrompt(request, impl_->DataUrls(request.frames_jpeg));
  }
  job->done = std::move(done);
  if (job->prompt.aspects.empty()) {  // nothing to ask: answer at once with an empty reply
    AnnotationReply reply;
    reply.model = impl_->opt.model;
    reply.attempts = 0;
    job->done(std::move(reply));
    return;
  }
  std::unique_lock<std::mutex> lock(impl_->mu);
  if (std::this_thread::get_id() != impl_->io_id) {
    size_t limit = static_cast<size_t>(impl_->opt.concurrency + impl_->opt.max_queued);
    impl_->cv.wait(lock, [&] { return impl_->outstanding < limit || impl_->stop; });
  }
  impl_->outstanding++;
  impl_->incoming.push_back(std::move(job));
  lock.unlock();
  curl_multi_wakeup(impl_->multi);
}

void OpenAiBackend::Drain() {
  std::unique_lock<std::mutex> lock(impl_->mu);
  impl_->cv.wait(lock, [&] { return impl_->outstanding == 0; });
}

OpenAiStats OpenAiBackend::Stats() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  OpenAiStats s = impl_->stats;
  return s;
}

Result<std::unique_ptr<Backend>> MakeOpenAiBackend(const OpenAiOptions& options) {
  OpenAiOptions opt = options;
  if (opt.endpoints.empty()) return Status::InvalidArgument("openai backend: no endpoint given (--endpoint URL)");
  if (opt.model.empty()) return Status::InvalidArgument("openai backend: no model given (--model NAME)");
  if (opt.concurrency < 1) return Status::InvalidArgument("openai backend: concurrency must be >= 1");
  if (opt.max_attempts < 1) return Status::InvalidArgument("openai backend: max attempts must be >= 1");
  if (opt.max_tokens < 1) return Status::InvalidArgument("openai backend: max tokens must be >= 1");
  if (opt.timeout_s <= 0 || opt.connect_timeout_s <= 0) {
    return Status::InvalidArgument("openai backend: timeouts must be > 0");
  }
  if (opt.max_queued < 0) opt.max_queued = opt.concurrency;
  if (opt.endpoint_failure_limit < 1) opt.endpoint_failure_limit = 1;

  DEMIAN_RETURN_IF_ERROR(CurlStatus());  // libcurl is loaded on first use (curl_loader.h)
  static std::once_flag curl_once;
  static CURLcode curl_init = CURLE_OK;
  std::call_once(curl_once, [] { curl_init = curl_global_init(CURL_GLOBAL_DEFAULT); });
  if (curl_init != CURLE_OK) return Status::Internal("openai backend: curl_global_init failed");

  auto impl = std::make_unique<OpenAiBackend::Impl>();
  for (std::string base : opt.endpoints) {
    if (base.rfind("http://", 0) != 0 && base.rfind("https://", 0) != 0) {
      return Status::InvalidArgument("openai backend: endpoint '" + base +
                                     "' is not an http(s) base URL like http://host:8000/v1");
    }
    while (!base.empty() && base.back() == '/') base.pop_back();
    Endpoint e;
    e.url = base + "/chat/completions";
    impl->endpoints.push_back(e);
  }
  impl->opt = opt;
  impl->chat = {opt.model, opt.max_tokens, opt.temperature, opt.no_thinking};
  if (const char* key = std::getenv(opt.api_key_env.c_str()); key && *key) {
    impl->api_key = key;
    impl->auth_header = "Authorization: Bearer " + impl->api_key;
  }
  impl->multi = curl_multi_init();
  if (!impl->multi) return Status::Internal("openai backend: curl_multi_init failed");
  curl_multi_setopt(impl->multi, CURLMOPT_MAXCONNECTS, static_cast<long>(opt.concurrency * 2));
  for (const auto& e : impl->endpoints) impl->stats.endpoints.push_back({e.url, 0, 0, 0});
  OpenAiBackend::Impl* raw = impl.get();
  std::unique_ptr<OpenAiBackend> backend(new OpenAiBackend(std::move(impl)));
  raw->io = std::thread([raw] { raw->Loop(); });
  {
    std::lock_guard<std::mutex> lock(raw->mu);
    raw->io_id = raw->io.get_id();
  }
  spdlog::info("openai: {} endpoint(s), model {}, concurrency {}{}", raw->endpoints.size(), opt.model,
               opt.concurrency, raw->api_key.empty() ? ", no API key" : ", API key from $" + opt.api_key_env);
  return std::unique_ptr<Backend>(std::move(backend));
}

}  // namespace demian::backend
