#include "serve/instructor.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <queue>
#include <thread>

#include <nlohmann/json.hpp>
#include <random>
#include <spdlog/spdlog.h>

#include "backend/http_client.h"
#include "backend/openai_request.h"
#include "common/aspects.h"
#include "instruct/instructor.h"
#include "results/rewards.h"
#include "serve/learned_source.h"
#include "video/frames.h"

namespace demian::serve {

namespace {

// --- a small thread pool whose pending work is dropped on destruction -----------------------

class Worker {
 public:
  explicit Worker(int threads, size_t max_queue) : max_queue_(max_queue) {
    for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Loop(); });
  }
  ~Worker() {
    {
      std::lock_guard lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_) t.join();
  }
  // Runs `fn` at or after `when`. Returns false when the queue is full.
  bool Schedule(std::chrono::steady_clock::time_point when, std::function<void()> fn) {
    {
      std::lock_guard lock(mu_);
      if (queue_.size() >= max_queue_) return false;
      queue_.push({when, seq_++, std::move(fn)});
    }
    cv_.notify_one();
    return true;
  }

 private:
  struct Item {
    std::chrono::steady_clock::time_point when;
    uint64_t seq;
    std::function<void()> fn;
    bool operator>(const Item& o) const { return when != o.when ? when > o.when : seq > o.seq; }
  };

  void Loop() {
    std::unique_lock lock(mu_);
    while (!stop_) {
      if (queue_.empty()) {
        cv_.wait(lock);
        continue;
      }
      auto when = queue_.top().when;
      if (std::chrono::steady_clock::now() < when) {
        cv_.wait_until(lock, when);
        continue;
      }
      // priority_queue::top is const; the function object is moved out before pop.
      auto fn = std::move(const_cast<Item&>(queue_.top()).fn);
      queue_.pop();
      lock.unlock();
      fn();
      lock.lock();
    }
  }

  std::mutex mu_;
  std::condition_variable cv_;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue_;
  uint64_t seq_ = 0;
  bool stop_ = false;
  size_t max_queue_;
  std::vector<std::thread> threads_;
};

// --- text:TEXT -------------------------------------------------------------------------------

class TextSource : public InstructionSource {
 public:
  TextSource(std::string text, std::chrono::milliseconds delay)
      : text_(std::move(text)), delay_(delay), worker_(1, 4096) {}

  void Ask(InstructorInput input, InstructorCallback done) override {
    auto answer = ValidateAnnotation(text_);
    auto shared = std::make_shared<InstructorCallback>(std::move(done));
    if (!worker_.Schedule(std::chrono::steady_clock::now() + delay_,
                          [shared, answer = std::move(answer)]() mutable { (*shared)(std::move(answer)); })) {
      (*shared)(Status::Unavailable("text instructor: too many pending questions"));
    }
  }
  std::string Describe() const override {
    return "text(" + std::to_string(text_.size()) + " chars, delay " + std::to_string(delay_.count()) + " ms)";
  }

 private:
  std::string text_;
  std::chrono::milliseconds delay_;
  Worker worker_;  // last: joined before the members it uses are destroyed
};

// --- openai ----------------------------------------------------------------------------------

// A frame as the data: URL of its JPEG (video::EncodeJpeg, backend::JpegDataUrl).
Result<std::string> JpegDataUrl(const Image& image, int quality) {
  auto jpeg = video::EncodeJpeg(image, quality);
  if (!jpeg.ok()) return Status::InvalidArgument("instructor image: " + jpeg.status().message());
  return backend::JpegDataUrl(*jpeg);
}

// The transport is the project's HTTP client (backend/http_client.h): connect timeout, retries
// with backoff or Retry-After (options.max_attempts), the key sent as a bearer key and redacted.
// Frames are encoded on the worker thread; answers arrive on the client's I/O thread.
class OpenAiSource : public InstructionSource {
 public:
  static constexpr int kMaxOutstanding = 256;

  OpenAiSource(InstructionSourceOptions options, std::string url, std::unique_ptr<backend::HttpClient> client)
      : options_(std::move(options)),
        url_(std::move(url)),
        client_(std::move(client)),
        worker_(std::make_unique<Worker>(1, kMaxOutstanding)) {}

  // Drops what is not answered yet: pending encodes with the worker, requests with the client
  // (whose cancelled results are not passed on).
  ~OpenAiSource() override {
    closing_ = true;
    worker_.reset();
    client_.reset();
  }

  void Ask(InstructorInput input, InstructorCallback done) override {
    auto shared = std::make_shared<InstructorCallback>(std::move(done));
    if (outstanding_.fetch_add(1) >= kMaxOutstanding) {
      outstanding_--;
      return (*shared)(Status::Unavailable(Where() + ": too many pending questions"));
    }
    auto in = std::make_shared<InstructorInput>(std::move(input));
    if (!worker_->Schedule(std::chrono::steady_clock::now(), [this, shared, in] { Send(*in, shared); })) {
      outstanding_--;
      (*shared)(Status::Unavailable(Where() + ": too many pending questions"));
    }
  }

  std::string Describe() const override { return "openai(" + url_ + ", " + options_.model + ")"; }

 private:
  std::string Where() const { return "openai instructor at " + url_; }

  Result<std::string> Body(const InstructorInput& in) const {
    nlohmann::json content = nlohmann::json::array();
    for (size_t k = 0; k < in.images.size() && k < 3; ++k) {
      DEMIAN_ASSIGN_OR_RETURN(std::string url, JpegDataUrl(in.images[k], options_.jpeg_quality));
      content.push_back({{"type", "image_url"}, {"image_url", {{"url", std::move(url)}}}});
    }
    std::string text = in.task;
    if (in.phase >= 0) {
      text += "\n(phase " + std::to_string(in.phase + 1) + " of " + std::to_string(in.phase_count) + ")";
    }
    content.push_back({{"type", "text"}, {"text", text}});
    nlohmann::json messages = nlohmann::json::array();
    if (!options_.system_prompt.empty()) messages.push_back({{"role", "system"}, {"content", options_.system_prompt}});
    messages.push_back({{"role", "user"}, {"content", std::move(content)}});
    nlohmann::json body = {{"model", options_.model.empty() ? "instructor" : options_.model},
                           {"messages", std::move(messages)},
                           {"max_tokens", options_.max_tokens},
                           {"temperature", 0}};
    return body.dump();
  }

  // On the worker thread: encodes the frames and posts the question.
  void Send(const InstructorInput& in, const std::shared_ptr<InstructorCallback>& done) {
    auto body = Body(in);
    if (!body.ok()) {
      outstanding_--;
      return (*done)(body.status());
    }
    client_->Post(std::move(*body), nullptr, [this, done](backend::HttpResult result) {
      outstanding_--;
      if (closing_) return;  // the source is being destroyed: the answer is dropped
      if (!result.status.ok()) return (*done)(Status(result.status.code(), Where() + ": " + result.status.message()));
      (*done)(ParseInstructorReply(result.body, Where()));
    });
  }

  InstructionSourceOptions options_;
  std::string url_;
  std::atomic<int> outstanding_{0};
  std::atomic<bool> closing_{false};
  std::unique_ptr<backend::HttpClient> client_;
  std::unique_ptr<Worker> worker_;  // destroyed before client_ (the destructor)
};

Result<std::unique_ptr<InstructionSource>> MakeOpenAiSource(const InstructionSourceOptions& options) {
  if (options.endpoint.empty()) {
    return Status::InvalidArgument("--instructor openai needs --instructor-endpoint URL (e.g. http://127.0.0.1:8002/v1)");
  }
  if (options.endpoint.rfind("http://", 0) != 0 && options.endpoint.rfind("https://", 0) != 0) {
    return Status::InvalidArgument("instructor endpoint '" + options.endpoint + "' must start with http:// or https://");
  }
  std::string url = options.endpoint;
  while (!url.empty() && url.back() == '/') url.pop_back();
  if (url.size() < 17 || url.substr(url.size() - 17) != "/chat/completions") url += "/chat/completions";
  backend::HttpClientOptions http;
  http.name = "openai instructor";
  http.urls = {url};
  http.concurrency = 2;
  http.connect_timeout_s = std::chrono::duration<double>(options.connect_timeout).count();
  http.timeout_s = std::chrono::duration<double>(options.timeout).count();
  http.max_attempts = options.max_attempts;
  http.api_key = options.api_key;
  DEMIAN_ASSIGN_OR_RETURN(auto client, backend::HttpClient::Make(http));
  return std::unique_ptr<InstructionSource>(std::make_unique<OpenAiSource>(options, std::move(url), std::move(client)));
}

// --- embedded, fixed:ASPECT, random: the instruct module's retrieval instructor ----------------

class StoreSource : public InstructionSource {
 public:
  enum class Kind { kEmbedded, kFixed, kRandom };
  StoreSource(Kind kind, std::string aspect, uint64_t seed, std::string store,
              std::shared_ptr<const instruct::EmbeddedInstructor> instructor)
      : kind_(kind), aspect_(std::move(aspect)), rng_(seed), store_(std::move(store)),
        instructor_(std::move(instructor)), worker_(1, 4096) {}

  void Ask(InstructorInput input, InstructorCallback done) override {
    // The proxy asks once per episode (or phase), so the random aspect is drawn here, in the
    // order questions arrive, and logged so a run can be audited.
    std::string aspect = aspect_;
    if (kind_ == Kind::kRandom) {
      std::lock_guard lock(mu_);
      aspect = std::string(kAspects[((rng_() >> 32) * 4) >> 32]);
      spdlog::info("random instructor: question {} ('{}') -> {}", asked_++, input.task, aspect);
    }
    auto shared = std::make_shared<InstructorCallback>(std::move(done));
    auto in = std::make_shared<InstructorInput>(std::move(input));
    if (!worker_.Schedule(std::chrono::steady_clock::now(), [this, shared, in, aspect] {
          auto a = kind_ == Kind::kEmbedded ? instructor_->Ask(in->task, in->images)
                                            : instructor_->AskFixed(in->task, in->images, aspect);
          if (!a.ok()) return (*shared)(a.status());
          if (!a->text) return (*shared)(std::optional<std::string>());
          (*shared)(ValidateAnnotation(*a->text));
        })) {
      (*shared)(Status::Unavailable(Describe() + ": too many pending questions"));
    }
  }
  std::string Describe() const override {
    const char* k = kind_ == Kind::kEmbedded ? "embedded" : kind_ == Kind::kFixed ? "fixed" : "random";
    return std::string(k) + (kind_ == Kind::kFixed ? ":" + aspect_ : "") + "(" + store_ + ", " +
           std::to_string(instructor_->entries().size()) + " segments)";
  }

 private:
  Kind kind_;
  std::string aspect_;
  std::mutex mu_;
  std::mt19937_64 rng_;
  uint64_t asked_ = 0;
  std::string store_;
  std::shared_ptr<const instruct::EmbeddedInstructor> instructor_;
  Worker worker_;  // last: joined first
};

Result<std::unique_ptr<InstructionSource>> MakeStoreSource(const std::string& name, const std::string& arg,
                                                           const InstructionSourceOptions& options) {
  if (options.store_path.empty())
    return Status::InvalidArgument("--instructor " + name + " needs --store (an annotation store)");
  results::RewardTable table;  // fixed and random need captions only
  if (name == "embedded") {
    if (options.rewards_path.empty())
      return Status::InvalidArgument("--instructor embedded needs --rewards (rewards.json or RESULTS)");
    DEMIAN_ASSIGN_OR_RETURN(table, results::LoadRewards(options.rewards_path));
  }
  DEMIAN_ASSIGN_OR_RETURN(auto ins, instruct::EmbeddedInstructor::Build(options.store_path, "", std::move(table), {}));
  auto shared = std::make_shared<const instruct::EmbeddedInstructor>(std::move(ins));
  auto kind = name == "embedded" ? StoreSource::Kind::kEmbedded
              : name == "fixed"  ? StoreSource::Kind::kFixed
                                 : StoreSource::Kind::kRandom;
  return std::unique_ptr<InstructionSource>(
      std::make_unique<StoreSource>(kind, arg, options.seed, options.store_path, std::move(shared)));
}

std::mutex& RegistryMutex() {
  static std::mutex mu;
  return mu;
}
std::map<std::string, InstructionSourceFactory>& Registry() {
  static std::map<std::string, InstructionSourceFactory> registry;
  return registry;
}

}  // namespace

void RegisterInstructionSourceFactory(const std::string& name, InstructionSourceFactory factory) {
  std::lock_guard lock(RegistryMutex());
  if (factory) {
    Registry()[name] = std::move(factory);
  } else {
    Registry().erase(name);
  }
}

Result<std::unique_ptr<InstructionSource>> MakeInstructionSource(const std::string& spec,
                                                                 const InstructionSourceOptions& options) {
  const auto colon = spec.find(':');
  const std::string name = spec.substr(0, colon);
  const std::string arg = colon == std::string::npos ? "" : spec.substr(colon + 1);
  {
    std::lock_guard lock(RegistryMutex());
    auto it = Registry().find(name);
    if (it != Registry().end()) return it->second(arg, options);
  }
  if (name == "text") {
    return std::unique_ptr<InstructionSource>(std::make_unique<TextSource>(arg, options.delay));
  }
  if (name == "openai") return MakeOpenAiSource(options);
  if (name == "fixed") {
    if (!IsAspect(arg)) {
      return Status::InvalidArgument("--instructor fixed:ASPECT needs one of physical_motion, scene_composition, "
                                     "arm_pose, reasoning (got '" + arg + "'); for a constant text use text:TEXT");
    }
  }
  if (name == "embedded" || name == "fixed" || name == "random") return MakeStoreSource(name, arg, options);
  if (name == "learned") return MakeLearnedSource(options);
  return Status::InvalidArgument("unknown instructor '" + spec +
                                 "': expected embedded, learned, openai, fixed:ASPECT, random or text:TEXT");
}

}  // namespace demian::serve
