// openai.cc — see openai.h. The transport (endpoints, retries, backoff, timeouts, the key) is
// the HTTP client's (http_client.h); this file turns requests into chat bodies and replies into
// annotations: the corrective round, token counts and the per-aspect outcome. Everything after
// Submit runs on the client's I/O thread (its `check` and `done` callbacks), the only thread that
// touches a job once it is posted.
#include "backend/openai.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "backend/http_client.h"
#include "backend/openai_request.h"
#include "backend/reply.h"
#include "common/cpu_stages.h"
#include "common/log.h"

namespace demian::backend {

using Clock = std::chrono::steady_clock;

struct Job {
  ChatPrompt prompt;
  std::function<void(AnnotationReply)> done;
  std::vector<ChatCorrection> corrections;
  int attempts = 0;  // HTTP requests made in total (every body)
  bool started = false;
  Clock::time_point first_send{};
  std::map<std::string, std::string> texts;  // valid texts so far
  int64_t tokens_in = 0, tokens_out = 0;
  std::optional<int64_t> tokens_cached;
  // The last accepted reply (set by the client's check): its content and what was wrong with it.
  std::string content;
  ContentCheck check;
};

struct OpenAiBackend::Impl {
  OpenAiOptions opt;
  ChatOptions chat;
  std::unique_ptr<HttpClient> client;

  // Shared with Submit/Drain/Stats, under `mu`.
  mutable std::mutex mu;
  std::condition_variable cv;  // outstanding decreased
  size_t outstanding = 0;
  bool stop = false;
  int64_t corrections = 0;

  // Frames -> data URLs, remembered for the last few frame sets (the aspect calls of a segment
  // share one frames_jpeg vector): base64 once per segment instead of once per call.
  std::mutex cache_mu;
  struct CacheEntry {
    std::weak_ptr<const std::vector<std::string>> frames;
    std::shared_ptr<const std::vector<std::string>> urls;
  };
  std::deque<CacheEntry> url_cache;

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

  // Posts the job's current body (the prompt plus its corrective round, if any).
  void Send(std::shared_ptr<Job> job) {
    std::string body;
    {
      ScopedCpu cpu(CpuStage::kRequest);
      body = BuildChatBody(job->prompt, chat, job->corrections);
    }
    client->Post(
        std::move(body), [this, job](const std::string& reply, const std::string& url) { return Check(*job, reply, url); },
        [this, job](HttpResult result) { OnResult(job, std::move(result)); });
  }

  // A 2xx body: retried (an error) unless it is a chat completion with some content; its tokens
  // count either way once it parses.
  Status Check(Job& job, const std::string& body, const std::string& url) {
    ScopedCpu cpu(CpuStage::kValidate);
    Result<Completion> completion = ParseCompletion(body);
    if (!completion.ok()) return Status::Corrupt("bad reply from " + url + ": " + completion.status().message());
    const Usage& u = completion->usage;
    job.tokens_in += u.prompt_tokens.value_or(0);
    job.tokens_out += u.completion_tokens.value_or(0);
    if (u.cached_tokens) job.tokens_cached = job.tokens_cached.value_or(0) + *u.cached_tokens;
    job.check = ValidateContent(completion->content, job.prompt.aspects, job.prompt.max_sentences);
    if (job.check.empty) {
      std::string why = "empty reply from " + url;
      if (completion->finish_reason == "length") {
        why += " (finish_reason=length: the model spent max_tokens=" + std::to_string(opt.max_tokens) +
               " before answering; try --no-thinking or more max tokens)";
      }
      return Status::Corrupt(why);
    }
    job.content = std::move(completion->content);
    return Status::Ok();
  }

  void OnResult(const std::shared_ptr<Job>& job, HttpResult result) {
    job->attempts += result.attempts;
    if (!job->started && result.first_send) {
      job->started = true;
      job->first_send = *result.first_send;
    }
    if (result.cancelled) return Finish(*job, "cancelled: backend shut down");
    if (!result.status.ok()) return Finish(*job, result.status.message());
    for (auto& [aspect, text] : job->check.texts) job->texts.emplace(aspect, text);  // first valid wins
    bool all_valid = std::all_of(job->prompt.aspects.begin(), job->prompt.aspects.end(),
                                 [&](const std::string& a) { return job->texts.count(a) > 0; });
    if (all_valid) return Finish(*job, "");
    if (job->corrections.empty()) {
      // The invalid reply goes back as the assistant turn; bounded, it is untrusted.
      job->corrections.push_back({job->content.substr(0, 8192),
                                  CorrectionText(job->check, job->prompt.aspects, job->prompt.max_sentences)});
      {
        std::lock_guard<std::mutex> lock(mu);
        corrections++;
      }
      Send(job);  // a fresh attempt budget
      return;
    }
    std::map<std::string, std::string> errors;
    for (const auto& a : job->prompt.aspects) {
      if (!job->texts.count(a)) {
        auto e = job->check.errors.find(a);
        errors[a] = "invalid after a corrective retry: " +
                    client->Redact(e != job->check.errors.end() ? e->second : job->check.reason);
      }
    }
    Finish(*job, "", errors);
  }

  // Answers the job: `error` non-empty fails every aspect without a valid text; `errors` gives
  // per-aspect reasons instead.
  void Finish(Job& job, const std::string& error, const std::map<std::string, std::string>& errors = {}) {
    AnnotationReply reply;
    reply.tokens_in = job.tokens_in;
    reply.tokens_out = job.tokens_out;
    reply.tokens_cached = job.tokens_cached;
    reply.attempts = job.attempts;
    reply.model = opt.model;
    reply.latency_ms =
        job.started ? std::chrono::duration<double, std::milli>(Clock::now() - job.first_send).count() : 0;
    for (const auto& a : job.prompt.aspects) {
      AspectResult r;
      auto t = job.texts.find(a);
      if (t != job.texts.end()) {
        r.status = AnnotationStatus::kOk;
        r.text = t->second;
      } else {
        r.status = AnnotationStatus::kFailed;
        auto e = errors.find(a);
        r.error = e != errors.end() ? e->second : (error.empty() ? "no valid answer" : error);
      }
      reply.results[a] = std::move(r);
    }
    auto done = std::move(job.done);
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
  impl_->cv.notify_all();
  // Answers what is outstanding ("cancelled: backend shut down") and joins the I/O thread.
  impl_->client.reset();
}

std::string OpenAiBackend::model() const { return impl_->opt.model; }

void OpenAiBackend::Submit(AnnotationRequest request, std::function<void(AnnotationReply)> done) {
  auto job = std::make_shared<Job>();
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
  {
    std::unique_lock<std::mutex> lock(impl_->mu);
    if (!impl_->client->OnIoThread()) {
      size_t limit = static_cast<size_t>(impl_->opt.concurrency + impl_->opt.max_queued);
      impl_->cv.wait(lock, [&] { return impl_->outstanding < limit || impl_->stop; });
    }
    impl_->outstanding++;
  }
  impl_->Send(std::move(job));
}

void OpenAiBackend::Drain() {
  std::unique_lock<std::mutex> lock(impl_->mu);
  impl_->cv.wait(lock, [&] { return impl_->outstanding == 0; });
}

OpenAiStats OpenAiBackend::Stats() const {
  OpenAiStats s;
  static_cast<HttpStats&>(s) = impl_->client->Stats();
  std::lock_guard<std::mutex> lock(impl_->mu);
  s.corrections = impl_->corrections;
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

  HttpClientOptions http;
  http.name = "openai";
  for (std::string base : opt.endpoints) {
    if (base.rfind("http://", 0) != 0 && base.rfind("https://", 0) != 0) {
      return Status::InvalidArgument("openai backend: endpoint '" + base +
                                     "' is not an http(s) base URL like http://host:8000/v1");
    }
    while (!base.empty() && base.back() == '/') base.pop_back();
    http.urls.push_back(base + "/chat/completions");
  }
  static_cast<HttpTransportOptions&>(http) = opt;
  // The key comes from the environment only, read once here (openai.h).
  if (const char* key = std::getenv(opt.api_key_env.c_str()); key && *key) http.api_key = key;
  const bool keyed = !http.api_key.empty();

  auto impl = std::make_unique<OpenAiBackend::Impl>();
  impl->opt = opt;
  impl->chat = {opt.model, opt.max_tokens, opt.temperature, opt.no_thinking};
  DEMIAN_ASSIGN_OR_RETURN(impl->client, HttpClient::Make(http));  // NotFound: no libcurl (curl_loader.h)
  const size_t endpoints = http.urls.size();
  std::unique_ptr<OpenAiBackend> backend(new OpenAiBackend(std::move(impl)));
  spdlog::info("openai: {} endpoint(s), model {}, concurrency {}{}", endpoints, opt.model, opt.concurrency,
               keyed ? ", API key from $" + opt.api_key_env : ", no API key");
  return std::unique_ptr<Backend>(std::move(backend));
}

}  // namespace demian::backend
