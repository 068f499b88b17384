#include "serve/openai_source.h"

#include <atomic>
#include <nlohmann/json.hpp>

#include "backend/http_client.h"
#include "backend/openai_request.h"
#include "serve/instructor_reply.h"
#include "serve/source_worker.h"
#include "video/frames.h"

namespace demian::serve {

namespace {

constexpr int kMaxOutstanding = 256;

// A frame as the data: URL of its JPEG (video::EncodeJpeg, backend::JpegDataUrl).
Result<std::string> JpegDataUrl(const Image& image, int quality) {
  auto jpeg = video::EncodeJpeg(image, quality);
  if (!jpeg.ok()) return Status::InvalidArgument("instructor image: " + jpeg.status().message());
  return backend::JpegDataUrl(*jpeg);
}

class OpenAiSource : public InstructionSource {
 public:
  OpenAiSource(InstructionSourceOptions options, std::string url, std::unique_ptr<backend::HttpClient> client)
      : options_(std::move(options)),
        url_(std::move(url)),
        client_(std::move(client)),
        worker_(std::make_unique<SourceWorker>(1, kMaxOutstanding)) {}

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
  std::unique_ptr<SourceWorker> worker_;  // destroyed before client_ (the destructor)
};

}  // namespace

Result<std::unique_ptr<InstructionSource>> MakeOpenAiSource(const InstructionSourceOptions& options) {
  if (options.endpoint.empty()) {
    return Status::InvalidArgument(
        "--instructor openai needs --instructor-endpoint URL (e.g. http://127.0.0.1:8002/v1)");
  }
  if (options.endpoint.rfind("http://", 0) != 0 && options.endpoint.rfind("https://", 0) != 0) {
    return Status::InvalidArgument("instructor endpoint '" + options.endpoint +
                                   "' must start with http:// or https://");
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

}  // namespace demian::serve
