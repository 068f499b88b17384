#include "serve/instructor.h"

#include "backend/reply.h"
#include "common/aspects.h"
#include "instruct/instructor.h"
#include "serve/instructor_factory.h"
#include "serve/store_source.h"

#include <gtest/gtest.h>
#include <sys/socket.h>

#include <future>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <nlohmann/json.hpp>

namespace demian::serve {
namespace {
namespace instructor_test {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

InstructorAnswer AskAndWait(InstructionSource& source, InstructorInput in, std::chrono::seconds limit = std::chrono::seconds(20)) {
  std::promise<InstructorAnswer> p;
  auto f = p.get_future();
  source.Ask(std::move(in), [&p](InstructorAnswer a) { p.set_value(std::move(a)); });
  if (f.wait_for(limit) != std::future_status::ready) return Status::Internal("no answer in time");
  return f.get();
}

TEST(Instructor, CountsSentencesWithTheAnnotatorsCounter) {
  using backend::CountSentences;
  EXPECT_EQ(CountSentences("The gripper moves down."), 1);
  EXPECT_EQ(CountSentences("Reach the mug. Then lift it!"), 2);
  EXPECT_EQ(CountSentences("Reach. Grasp. Lift."), 3);
  EXPECT_EQ(CountSentences("Move 3.5 cm left, e.g. toward the bowl."), 1);
  EXPECT_EQ(CountSentences("no terminator"), 1);
  EXPECT_EQ(CountSentences("Wait... then go."), 1);  // an ellipsis ends no sentence (was 2 here)
  EXPECT_EQ(CountSentences(""), 0);
}

TEST(Instructor, ValidatesAnnotations) {
  EXPECT_FALSE(ValidateAnnotation("  ")->has_value());  // abstain
  EXPECT_EQ(**ValidateAnnotation("  \"Grasp the mug.\" \n"), "Grasp the mug.");
  EXPECT_EQ(**ValidateAnnotation("Line one.\nLine two."), "Line one. Line two.");
  auto three = ValidateAnnotation("One. Two. Three.");
  ASSERT_FALSE(three.ok());
  EXPECT_EQ(three.status().code(), StatusCode::kCorrupt);
  EXPECT_FALSE(ValidateAnnotation(std::string(700, 'a')).ok());
}

TEST(Instructor, TextSourceAnswersAfterItsDelay) {
  InstructionSourceOptions o;
  o.delay = std::chrono::milliseconds(150);
  auto src = MakeInstructionSource("text:Grasp the handle first.", o);
  ASSERT_TRUE(src.ok()) << src.status().ToString();
  auto t0 = std::chrono::steady_clock::now();
  auto a = AskAndWait(**src, {"open the drawer", {}});
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(**a, "Grasp the handle first.");
  EXPECT_GE(s, 0.14);
  auto abstain = MakeInstructionSource("text:", o);
  ASSERT_TRUE(abstain.ok());
  auto b = AskAndWait(**abstain, {"x", {}});
  ASSERT_TRUE(b.ok());
  EXPECT_FALSE(b->has_value());
}

TEST(Instructor, DestroyingASourceDropsPendingAnswers) {
  InstructionSourceOptions o;
  o.delay = std::chrono::milliseconds(5000);
  auto src = MakeInstructionSource("text:late", o);
  ASSERT_TRUE(src.ok());
  std::atomic<bool> called{false};
  (*src)->Ask({"t", {}}, [&](InstructorAnswer) { called = true; });
  auto t0 = std::chrono::steady_clock::now();
  src->reset();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(2));
  EXPECT_FALSE(called);
}

// dynamic-instructor: the answer for a phase of a composite task replaces the prompt, so a
// store-backed source answers that phase's atomic instruction and then its caption of it.
TEST(Instructor, StoreSourceAnswersAPhaseWithItsInstructionThenItsCaption) {
  std::vector<instruct::IndexEntry> entries;
  for (const char* task : {"open the drawer", "press the button"}) {
    std::map<std::string, std::string> captions;
    for (const auto& a : kAspects) captions[std::string(a)] = std::string(a) + " while you " + task + ".";
    entries.push_back({task, static_cast<int64_t>(entries.size()), std::string("s") + task, captions, {}});
  }
  auto ins = instruct::EmbeddedInstructor::FromEntries(entries, {}, {});
  ASSERT_TRUE(ins.ok()) << ins.status().ToString();
  auto shared = std::make_shared<const instruct::EmbeddedInstructor>(std::move(*ins));
  auto src = MakeStoreSource("fixed", "arm_pose", 0, "toy", shared);
  ASSERT_TRUE(src.ok()) << src.status().ToString();
  InstructorInput in{"open the drawer, then press the button", {}, 1, 2};
  auto a = AskAndWait(**src, in);
  ASSERT_TRUE(a.ok() && a->has_value()) << (a.ok() ? "abstained" : a.status().ToString());
  EXPECT_EQ(**a, "press the button arm_pose while you press the button.");
  in.phase = 0;
  a = AskAndWait(**src, in);
  ASSERT_TRUE(a.ok() && a->has_value());
  EXPECT_EQ(**a, "open the drawer arm_pose while you open the drawer.");
  // An atomic question is answered with the caption alone, as before.
  a = AskAndWait(**src, {"press the button", {}});
  ASSERT_TRUE(a.ok() && a->has_value());
  EXPECT_EQ(**a, "arm_pose while you press the button.");
  // A composite that does not split into phase_count known tasks: abstain (the prompt stays).
  a = AskAndWait(**src, {"open the drawer, then juggle", {}, 0, 2});
  ASSERT_TRUE(a.ok());
  EXPECT_FALSE(a->has_value());
  // No caption of the aspect for the task: the instruction alone.
  entries[1].captions.erase("arm_pose");
  auto bare = instruct::EmbeddedInstructor::FromEntries(entries, {}, {});
  ASSERT_TRUE(bare.ok());
  auto src2 = MakeStoreSource("fixed", "arm_pose", 0, "toy",
                              std::make_shared<const instruct::EmbeddedInstructor>(std::move(*bare)));
  ASSERT_TRUE(src2.ok());
  a = AskAndWait(**src2, {"open the drawer, then press the button", {}, 1, 2});
  ASSERT_TRUE(a.ok() && a->has_value());
  EXPECT_EQ(**a, "press the button");
  EXPECT_FALSE(MakeStoreSource("embedded", "", 0, "toy", nullptr).ok());
}

TEST(Instructor, FactoryErrors) {
  InstructionSourceOptions o;
  auto embedded = MakeInstructionSource("embedded", o);
  ASSERT_FALSE(embedded.ok());
  // The store-backed sources need --store (and --rewards for embedded).
  EXPECT_EQ(embedded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(embedded.status().message().find("--store"), std::string::npos) << embedded.status().message();
  EXPECT_EQ(MakeInstructionSource("fixed:reasoning", o).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeInstructionSource("fixed:colour", o).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeInstructionSource("random", o).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeInstructionSource("openai", o).status().code(), StatusCode::kInvalidArgument);  // no endpoint
  EXPECT_EQ(MakeInstructionSource("bogus", o).status().code(), StatusCode::kInvalidArgument);
}

TEST(Instructor, RegisteredFactoryTakesPrecedence) {
  struct Echo : InstructionSource {
    std::string arg;
    void Ask(InstructorInput in, InstructorCallback done) override { done(std::optional<std::string>(arg + ":" + in.task)); }
    std::string Describe() const override { return "echo"; }
  };
  RegisterInstructionSourceFactory("random", [](const std::string& arg, const InstructionSourceOptions&) {
    auto e = std::make_unique<Echo>();
    e->arg = arg.empty() ? "r" : arg;
    return Result<std::unique_ptr<InstructionSource>>(std::unique_ptr<InstructionSource>(std::move(e)));
  });
  auto src = MakeInstructionSource("random", {});
  ASSERT_TRUE(src.ok());
  EXPECT_EQ(**AskAndWait(**src, {"task", {}}), "r:task");
  RegisterInstructionSourceFactory("random", nullptr);
}

// A one-shot HTTP server standing in for an OpenAI-compatible endpoint: records the request
// body and answers with `status` and `body`.
class FakeChatServer {
 public:
  FakeChatServer(int status, std::string body) : acceptor_(ioc_, {net::ip::make_address("127.0.0.1"), 0}) {
    thread_ = std::thread([this, status, body] {
      for (int i = 0; i < 1; ++i) {
        tcp::socket s(ioc_);
        beast::error_code ec;
        acceptor_.accept(s, ec);
        if (ec) return;
        beast::flat_buffer buf;
        http::request<http::string_body> req;
        http::read(s, buf, req, ec);
        request_body_ = req.body();
        auto auth = req[http::field::authorization];
        auth_.assign(auth.data(), auth.size());
        target_.assign(req.target().data(), req.target().size());
        http::response<http::string_body> res(static_cast<http::status>(status), 11);
        res.body() = body;
        res.set(http::field::content_type, "application/json");
        res.prepare_payload();
        http::write(s, res, ec);
      }
    });
  }
  ~FakeChatServer() {
    ::shutdown(acceptor_.native_handle(), SHUT_RDWR);  // wakes an accept still waiting
    thread_.join();
  }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(acceptor_.local_endpoint().port()) + "/v1"; }
  std::string request_body_, auth_, target_;

 private:
  net::io_context ioc_;
  tcp::acceptor acceptor_;
  std::thread thread_;
};

std::string ChatReply(const std::string& content) {
  return nlohmann::json({{"choices", {{{"message", {{"role", "assistant"}, {"content", content}}}}}}}).dump();
}

Image Gray(int w, int h) {
  Image img;
  img.width = w;
  img.height = h;
  img.rgb.assign(static_cast<size_t>(w) * h * 3, 128);
  return img;
}

TEST(Instructor, OpenAiSourceSendsImagesAndTaskAndReadsTheAnswer) {
  FakeChatServer server(200, ChatReply("Grasp the mug by its handle."));
  InstructionSourceOptions o;
  o.endpoint = server.url();
  o.model = "instructor-7b";
  o.api_key = "sk-test";
  auto src = MakeInstructionSource("openai", o);
  ASSERT_TRUE(src.ok());
  InstructorInput in{"pick up the mug", {Gray(32, 24), Gray(32, 24), Gray(32, 24)}};
  auto a = AskAndWait(**src, in);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(**a, "Grasp the mug by its handle.");
  EXPECT_EQ(server.target_, "/v1/chat/completions");
  EXPECT_EQ(server.auth_, "Bearer sk-test");
  auto body = nlohmann::json::parse(server.request_body_);
  EXPECT_EQ(body["model"], "instructor-7b");
  const auto& content = body["messages"].back()["content"];
  ASSERT_EQ(content.size(), 4u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(content[i]["type"], "image_url");
    EXPECT_EQ(content[i]["image_url"]["url"].get<std::string>().rfind("data:image/jpeg;base64,/9j/", 0), 0u);
  }
  EXPECT_EQ(content[3]["text"], "pick up the mug");
}

TEST(Instructor, OpenAiSourceRejectsLongAnswersAndReportsHttpErrors) {
  {
    FakeChatServer server(200, ChatReply("One. Two. Three."));
    InstructionSourceOptions o;
    o.endpoint = server.url();
    auto a = AskAndWait(**MakeInstructionSource("openai", o), {"t", {}});
    ASSERT_FALSE(a.ok());
    EXPECT_EQ(a.status().code(), StatusCode::kCorrupt);
  }
  {
    FakeChatServer server(503, "{\"error\":\"overloaded\"}");
    InstructionSourceOptions o;
    o.endpoint = server.url();
    auto a = AskAndWait(**MakeInstructionSource("openai", o), {"t", {}});
    ASSERT_FALSE(a.ok());
    EXPECT_EQ(a.status().code(), StatusCode::kUnavailable);
    EXPECT_NE(a.status().message().find("HTTP 503"), std::string::npos);
  }
  {
    FakeChatServer server(200, ChatReply(""));
    InstructionSourceOptions o;
    o.endpoint = server.url();
    auto a = AskAndWait(**MakeInstructionSource("openai", o), {"t", {}});
    ASSERT_TRUE(a.ok());
    EXPECT_FALSE(a->has_value());  // empty = abstain
  }
}

TEST(Instructor, OpenAiSourceReportsAnUnreachableEndpoint) {
  InstructionSourceOptions o;
  o.endpoint = "http://127.0.0.1:1/v1";
  o.timeout = std::chrono::milliseconds(2000);
  auto a = AskAndWait(**MakeInstructionSource("openai", o), {"t", {}});
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kUnavailable);
}

}  // namespace instructor_test
}  // namespace
}  // namespace demian::serve
