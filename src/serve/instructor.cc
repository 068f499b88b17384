#include "serve/instructor.h"

#include <curl/curl.h>

#include <algorithm>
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

#include "backend/curl_loader.h"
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

size_t AppendBody(char* ptr, size_t size, size_t nmemb, void* user) {
  auto* out = static_cast<std::string*>(user);
  constexpr size_t kMaxReply = 4 << 20;  // an instructor reply is a few hundred bytes
  if (out->size() + size * nmemb > kMaxReply) return 0;  // aborts the transfer
  out->append(ptr, size * nmemb);
  return size * nmemb;
}

class OpenAiSource : public InstructionSource {
 public:
  explicit OpenAiSource(InstructionSourceOptions options)
      : options_(std::move(options)), worker_(2, 256) {
    static std::once_flag curl_once;
    std::call_once(curl_once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
    url_ = options_.endpoint;
    while (!url_.empty() && url_.back() == '/') url_.pop_back();
    if (url_.size() < 17 || url_.substr(url_.size() - 17) != "/chat/completions") url_ += "/chat/completions";
  }

  void Ask(InstructorInput input, InstructorCallback done) override {
    auto shared = std::make_shared<InstructorCallback>(std::move(done));
    auto in = std::make_shared<InstructorInput>(std::move(input));
    if (!worker_.Schedule(std::chrono::steady_clock::now(), [this, shared, in] { (*shared)(AskNow(*in)); })) {
      (*shared)(Status::Unavailable("openai instructor at " + url_ + ": too many pending questions"));
    }
  }

  std::string Describe() const override { return "openai(" + url_ + ", " + options_.model + ")"; }

 private:
  InstructorAnswer AskNow(const InstructorInput& in) {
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
    std::string request = body.dump();

    DEMIAN_RETURN_IF_ERROR(backend::CurlStatus());  // libcurl is loaded on first use (curl_loader.h)
    CURL* curl = curl_easy_init();
    if (!curl) return Status::Internal("curl_easy_init failed");
    std::string reply;
    struct curl_slist* headers = curl_slist_append(nullptr, "Content-Type: application/json");
    std::string auth;
    if (!options_.api_key.empty()) {
      auth = "Authorization: Bearer " + options_.api_key;
      headers = curl_slist_append(headers, auth.c_str());
    }
    curl_easy_setopt(curl, CURLOPT_URL, url_.c_str());
    curl_easy_setopt(curl, CURLOPT_HTTPHEADER, headers);
    curl_easy_setopt(curl, CURLOPT_POSTFIELDS, request.c_str());
    curl_easy_setopt(curl, CURLOPT_POSTFIELDSIZE_LARGE, static_cast<curl_off_t>(request.size()));
    curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, AppendBody);
    curl_easy_setopt(curl, CURLOPT_WRITEDATA, &reply);
    curl_easy_setopt(curl, CURLOPT_TIMEOUT_MS, static_cast<long>(options_.timeout.count()));
    curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
    CURLcode rc = curl_easy_perform(curl);
    long http = 0;
    curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &http);
    curl_slist_free_all(headers);
    curl_easy_cleanup(curl);
    const std::string where = "openai instructor at " + url_;
    if (rc != CURLE_OK) return Status::Unavailable(where + ": " + curl_easy_strerror(rc));
    if (http != 200) {
      std::string snippet = reply.substr(0, 200);
      std::replace(snippet.begin(), snippet.end(), '\n', ' ');
      std::string msg = where + ": HTTP " + std::to_string(http) + ": " + snippet;
      if (http == 408 || http == 429 || http >= 500) return Status::Unavailable(msg);
      return Status::InvalidArgument(msg);
    }
    return ParseInstructorReply(reply, where);
  }

  InstructionSourceOptions options_;
  std::string url_;
  Worker worker_;  // last: joined first
};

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
  if (name == "openai") {
    if (options.endpoint.empty()) {
      return Status::InvalidArgument("--instructor openai needs --instructor-endpoint URL (e.g. http://127.0.0.1:8002/v1)");
    }
    if (options.endpoint.rfind("http://", 0) != 0 && options.endpoint.rfind("https://", 0) != 0) {
      return Status::InvalidArgument("instructor endpoint '" + options.endpoint + "' must start with http:// or https://");
    }
    return std::unique_ptr<InstructionSource>(std::make_unique<OpenAiSource>(options));
  }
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
