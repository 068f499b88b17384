#include "serve/text_source.h"

#include "serve/instructor_reply.h"
#include "serve/source_worker.h"

namespace demian::serve {

namespace {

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
  SourceWorker worker_;  // last: joined before the members it uses are destroyed
};

}  // namespace

std::unique_ptr<InstructionSource> MakeTextSource(std::string text, std::chrono::milliseconds delay) {
  return std::make_unique<TextSource>(std::move(text), delay);
}

}  // namespace demian::serve
