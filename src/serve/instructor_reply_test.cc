// The proxy (serve/) and the annotator (backend/) judge a caption by the same rule: a text the
// annotator stores as a valid one-aspect answer is one the proxy relays, and the reverse.
#include "serve/instructor_reply.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "backend/reply.h"

namespace demian::serve {
namespace {
namespace instructor_reply_test {

std::string ChatBody(const std::string& content) {
  return nlohmann::json({{"choices", {{{"message", {{"role", "assistant"}, {"content", content}}}}}}}).dump();
}

struct Case {
  const char* text;
  int sentences;  // by the shared counter
};

// Abbreviations, ellipses, decimals, quotes, brackets, runs of terminators.
const Case kCases[] = {
    {"It moves approx. 10 cm. Then it stops.", 2},
    {"Wait... then go.", 1},
    {"It pauses\xE2\x80\xA6 then moves on.", 1},
    {"Move the gripper 10.5 cm to the left.", 1},
    {"Lift it 0.25 m, then lower it 1.5 m.", 1},
    {"Use the cup, e.g. the red one, i.e. the left one.", 1},
    {"Place it near the bowl, etc. Then release.", 1},  // the splitter errs towards accepting
    {"He said \"stop.\" Then it stopped.", 2},
    {"Grasp the 'mug.' Lift it.", 2},
    {"Open the drawer (slowly.) Then close it.", 2},
    {"Reach. Grasp. Lift.", 3},
    {"Done!!! Next. And again?", 3},
    {"One sentence without a full stop", 1},
    {"Approx. 3 cm vs. 5 cm: move the smaller one.", 1},
};

TEST(InstructorReply, ProxyAndAnnotatorAgreeOnSentences) {
  const std::vector<std::string> aspect{"physical_motion"};
  for (const auto& c : kCases) {
    SCOPED_TRACE(c.text);
    EXPECT_EQ(backend::CountSentences(c.text), c.sentences);
    const bool annotator_accepts =
        backend::ValidateContent(nlohmann::json({{"physical_motion", c.text}}).dump(), aspect, kMaxAnnotationSentences)
            .ok();
    auto proxy = ValidateAnnotation(c.text);
    EXPECT_EQ(annotator_accepts, c.sentences <= kMaxAnnotationSentences);
    EXPECT_EQ(proxy.ok(), annotator_accepts) << (proxy.ok() ? "" : proxy.status().ToString());
    // The whole reply path of the openai instructor agrees too.
    auto reply = ParseInstructorReply(ChatBody(c.text), "test");
    EXPECT_EQ(reply.ok(), annotator_accepts);
    if (reply.ok()) {
      ASSERT_TRUE(reply->has_value());
      EXPECT_EQ(**reply, c.text);
    }
  }
}

TEST(InstructorReply, ParsesTheChatCompletionShapesTheAnnotatorParses) {
  // Content as text parts, a thinking block, a JSON-wrapped annotation, null content.
  auto parts = ParseInstructorReply(
      R"({"choices":[{"message":{"content":[{"type":"text","text":"Grasp "},{"type":"text","text":"the mug."}]}}]})",
      "t");
  ASSERT_TRUE(parts.ok()) << parts.status().ToString();
  EXPECT_EQ(**parts, "Grasp the mug.");
  auto think = ParseInstructorReply(ChatBody("<think>it is a mug</think> Grasp the handle."), "t");
  ASSERT_TRUE(think.ok());
  EXPECT_EQ(**think, "Grasp the handle.");
  auto wrapped = ParseInstructorReply(ChatBody(R"({"annotation": "Open it slowly."})"), "t");
  ASSERT_TRUE(wrapped.ok());
  EXPECT_EQ(**wrapped, "Open it slowly.");
  auto null_content = ParseInstructorReply(R"({"choices":[{"message":{"content":null},"finish_reason":"stop"}]})", "t");
  ASSERT_TRUE(null_content.ok());
  EXPECT_FALSE(null_content->has_value());  // abstain
  for (const char* bad : {"", "not json", "[]", R"({"choices":[]})", R"({"choices":[{"message":{"content":7}}]})"}) {
    auto r = ParseInstructorReply(bad, "endpoint");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kCorrupt) << bad;
    EXPECT_EQ(r.status().message().rfind("endpoint: ", 0), 0u) << r.status().message();
  }
}

}  // namespace instructor_reply_test
}  // namespace
}  // namespace demian::serve
