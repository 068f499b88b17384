// reply_test.cc — the reply parser/validator and the request builder (pure functions).
#include "backend/reply.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "backend/openai_request.h"

namespace demian::backend {
namespace {
namespace reply_test {

using nlohmann::json;

std::string Body(const json& content, const json& usage = nullptr, const std::string& finish = "stop") {
  json b = {{"model", "m"}, {"choices", json::array({{{"index", 0}, {"message", {{"role", "assistant"}, {"content", content}}}, {"finish_reason", finish}}})}};
  if (!usage.is_null()) b["usage"] = usage;
  return b.dump();
}

TEST(CountSentences, SplitsOnTerminatorsOnly) {
  EXPECT_EQ(CountSentences(""), 0);
  EXPECT_EQ(CountSentences("   "), 0);
  EXPECT_EQ(CountSentences("The arm moves left."), 1);
  EXPECT_EQ(CountSentences("The arm moves left"), 1);  // no final period still counts
  EXPECT_EQ(CountSentences("The arm moves left. It grasps the cup."), 2);
  EXPECT_EQ(CountSentences("Left! Then up? Then down."), 3);
  EXPECT_EQ(CountSentences("It moves 0.5 m forward and 1.25 m up."), 1);
  EXPECT_EQ(CountSentences("It moves to small objects, e.g. the cup, i.e. the red one."), 1);
  EXPECT_EQ(CountSentences("It moves approx. 10 cm. Then it stops."), 2);
  EXPECT_EQ(CountSentences("It pauses... then moves on."), 1);
  EXPECT_EQ(CountSentences("It pauses\xE2\x80\xA6 then moves on."), 1);
  EXPECT_EQ(CountSentences("He said \"stop.\" Then it stopped."), 2);
  EXPECT_EQ(CountSentences("Done!!! Next."), 2);
  EXPECT_EQ(CountSentences("..."), 0);
  EXPECT_EQ(CountSentences("E.G. something. Another."), 2);
}

TEST(StripFences, RemovesMarkdownFences) {
  EXPECT_EQ(StripFences("```json\n{\"a\": 1}\n```"), "{\"a\": 1}");
  EXPECT_EQ(StripFences("  ```\n{\"a\": 1}```  "), "{\"a\": 1}");
  EXPECT_EQ(StripFences("{\"a\": 1}"), "{\"a\": 1}");
  EXPECT_EQ(StripFences("```"), "```");
}

TEST(ParseCompletion, ReadsContentAndUsage) {
  auto c = ParseCompletion(Body("{\"physical_motion\": \"x\"}",
                                {{"prompt_tokens", 700}, {"completion_tokens", 12},
                                 {"prompt_tokens_details", {{"cached_tokens", 660}}}}));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->content, "{\"physical_motion\": \"x\"}");
  EXPECT_EQ(c->finish_reason, "stop");
  EXPECT_EQ(c->model, "m");
  EXPECT_EQ(c->usage.prompt_tokens, 700);
  EXPECT_EQ(c->usage.completion_tokens, 12);
  EXPECT_EQ(c->usage.cached_tokens, 660);
}

TEST(ParseCompletion, AbsentCachedTokensIsUnknownNotZero) {
  auto c = ParseCompletion(Body("x", {{"prompt_tokens", 7}, {"completion_tokens", 1}}));
  ASSERT_TRUE(c.ok());
  EXPECT_FALSE(c->usage.cached_tokens.has_value());
  auto d = ParseCompletion(Body("x", {{"prompt_tokens", 7}, {"prompt_tokens_details", nullptr}}));
  ASSERT_TRUE(d.ok());
  EXPECT_FALSE(d->usage.cached_tokens.has_value());
  EXPECT_FALSE(d->usage.completion_tokens.has_value());
  auto e = ParseCompletion(Body("x"));
  ASSERT_TRUE(e.ok());
  EXPECT_FALSE(e->usage.prompt_tokens.has_value());
}

TEST(ParseCompletion, ContentAsTextParts) {
  json parts = json::array({{{"type", "text"}, {"text", "{\"a\": "}}, {{"type", "text"}, {"text", "\"b\"}"}}});
  auto c = ParseCompletion(Body(parts));
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->content, "{\"a\": \"b\"}");
}

TEST(ParseCompletion, NullContentIsEmpty) {
  auto c = ParseCompletion(Body(nullptr, nullptr, "length"));
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->content, "");
  EXPECT_EQ(c->finish_reason, "length");
}

TEST(ParseCompletion, RejectsWhatIsNotACompletion) {
  auto a = ParseCompletion("<html>502</html>");
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(a.status().message().find("not JSON"), std::string::npos) << a.status().message();
  EXPECT_NE(ParseCompletion("[1,2]").status().message().find("not a JSON object"), std::string::npos);
  EXPECT_NE(ParseCompletion("{}").status().message().find("no choices[0]"), std::string::npos);
  EXPECT_NE(ParseCompletion("{\"choices\":[{}]}").status().message().find("no choices[0].message"), std::string::npos);
  EXPECT_NE(ParseCompletion("{\"choices\":[{\"message\":{\"content\":5}}]}").status().message().find("content is a number"),
            std::string::npos);
  auto err = ParseCompletion("{\"error\":{\"message\":\"model overloaded\"}}");
  EXPECT_NE(err.status().message().find("model overloaded"), std::string::npos);
}

TEST(ValidateContent, AcceptsPerAspectAndJointShapes) {
  auto one = ValidateContent("{\"physical_motion\": \"  The arm moves left.  \"}", {"physical_motion"}, 2);
  ASSERT_TRUE(one.ok()) << one.reason;
  EXPECT_EQ(one.texts["physical_motion"], "The arm moves left.");
  auto joint = ValidateContent(
      "```json\n{\"physical_motion\":\"a.\",\"scene_composition\":\"b.\",\"arm_pose\":\"c.\",\"reasoning\":\"d.\",\"extra\":1}\n```",
      AllAspects(), 2);
  ASSERT_TRUE(joint.ok()) << joint.reason;
  EXPECT_EQ(joint.texts.size(), 4u);
  EXPECT_EQ(joint.texts["reasoning"], "d.");
}

TEST(ValidateContent, NamesEachProblem) {
  auto missing = ValidateContent("{\"annotation\": \"x\"}", {"physical_motion"}, 2);
  EXPECT_FALSE(missing.ok());
  EXPECT_EQ(missing.errors["physical_motion"], "reply has no 'physical_motion' field");
  auto number = ValidateContent("{\"arm_pose\": 3}", {"arm_pose"}, 2);
  EXPECT_EQ(number.errors["arm_pose"], "'arm_pose' is a number, not a string");
  auto blank = ValidateContent("{\"arm_pose\": \"  \"}", {"arm_pose"}, 2);
  EXPECT_EQ(blank.errors["arm_pose"], "'arm_pose' is empty");
  auto three = ValidateContent("{\"arm_pose\": \"A. B. C.\"}", {"arm_pose"}, 2);
  EXPECT_EQ(three.errors["arm_pose"], "3 sentences > 2 in 'arm_pose'");
  EXPECT_EQ(three.reason, "3 sentences > 2 in 'arm_pose'");
  auto prose = ValidateContent("The arm moves left.", {"arm_pose"}, 2);
  EXPECT_EQ(prose.reason.rfind("not JSON", 0), 0u) << prose.reason;
  EXPECT_FALSE(prose.empty);
  auto array = ValidateContent("[\"x\"]", {"arm_pose"}, 2);
  EXPECT_EQ(array.reason, "reply is a JSON array, not an object");
}

TEST(ValidateContent, EmptyIsReportedSeparately) {
  for (const char* c : {"", "   \n", "```json\n```"}) {
    auto r = ValidateContent(c, {"arm_pose"}, 2);
    EXPECT_TRUE(r.empty) << c;
    EXPECT_FALSE(r.ok());
    EXPECT_EQ(r.errors.count("arm_pose"), 1u);
  }
}

TEST(ValidateContent, JointModeKeepsValidFieldsAndNamesInvalidOnes) {
  auto r = ValidateContent("{\"physical_motion\":\"ok.\",\"arm_pose\":\"A. B. C.\"}",
                           {"physical_motion", "arm_pose", "reasoning"}, 2);
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.texts.count("physical_motion"), 1u);
  EXPECT_EQ(r.errors["arm_pose"], "3 sentences > 2 in 'arm_pose'");
  EXPECT_EQ(r.errors["reasoning"], "reply has no 'reasoning' field");
  EXPECT_EQ(r.reason, "3 sentences > 2 in 'arm_pose'; reply has no 'reasoning' field");
}

TEST(Base64, MatchesRfc4648Vectors) {
  EXPECT_EQ(Base64Encode(""), "");
  EXPECT_EQ(Base64Encode("f"), "Zg==");
  EXPECT_EQ(Base64Encode("fo"), "Zm8=");
  EXPECT_EQ(Base64Encode("foo"), "Zm9v");
  EXPECT_EQ(Base64Encode("foob"), "Zm9vYg==");
  EXPECT_EQ(Base64Encode("fooba"), "Zm9vYmE=");
  EXPECT_EQ(Base64Encode("foobar"), "Zm9vYmFy");
  EXPECT_EQ(Base64Encode(std::string("\xff\xd8\x00", 3)), "/9gA");
}

AnnotationRequest Request(const std::vector<std::string>& aspects) {
  AnnotationRequest r;
  r.aspects = aspects;
  r.system_text = "You annotate robot demonstrations.";
  r.context_text = "Task: pick up the cube.";
  r.frames_jpeg = std::make_shared<std::vector<std::string>>(std::vector<std::string>{"\xff\xd8jpeg1\xff\xd9", "\xff\xd8jpeg2\xff\xd9"});
  for (const auto& a : AllAspects()) r.instructions[a] = "Describe " + a + ".";
  r.max_sentences = 2;
  return r;
}

std::shared_ptr<const std::vector<std::string>> Urls(const AnnotationRequest& r) {
  auto v = std::make_shared<std::vector<std::string>>();
  for (const auto& f : *r.frames_jpeg) v->push_back(JpegDataUrl(f));
  return v;
}

TEST(BuildChatBody, LayoutSharedPartFirstInstructionLast) {
  AnnotationRequest r = Request({"arm_pose"});
  ChatOptions o{"qwen", 128, 0.1, true};
  json body = json::parse(BuildChatBody(MakeChatPrompt(r, Urls(r)), o, {}));
  EXPECT_EQ(body["model"], "qwen");
  EXPECT_EQ(body["max_tokens"], 128);
  EXPECT_EQ(body["chat_template_kwargs"]["enable_thinking"], false);
  EXPECT_EQ(body["response_format"]["type"], "json_schema");
  EXPECT_EQ(body["response_format"]["json_schema"]["strict"], true);
  EXPECT_EQ(body["response_format"]["json_schema"]["schema"]["required"], json::array({"arm_pose"}));
  ASSERT_EQ(body["messages"].size(), 2u);
  EXPECT_EQ(body["messages"][0]["role"], "system");
  const json& parts = body["messages"][1]["content"];
  ASSERT_EQ(parts.size(), 5u);  // intro, 2 images, context, instruction
  EXPECT_EQ(parts[0]["type"], "text");
  EXPECT_EQ(parts[1]["image_url"]["url"], JpegDataUrl("\xff\xd8jpeg1\xff\xd9"));
  EXPECT_EQ(parts[2]["type"], "image_url");
  EXPECT_EQ(parts[3]["text"], "Task: pick up the cube.");
  std::string instruction = parts[4]["text"];
  EXPECT_NE(instruction.find("Describe arm_pose."), std::string::npos);
  EXPECT_NE(instruction.find("{\"arm_pose\": \"...\"}"), std::string::npos);
  EXPECT_NE(instruction.find("at most 2 sentences"), std::string::npos);
  EXPECT_FALSE(json::parse(BuildChatBody(MakeChatPrompt(r, Urls(r)), ChatOptions{"q"}, {})).contains("chat_template_kwargs"));
}

TEST(BuildChatBody, BytesBeforeTheInstructionAreIdenticalAcrossAspects) {
  std::vector<std::string> bodies, instructions;
  for (const auto& a : AllAspects()) {
    AnnotationRequest r = Request({a});
    ChatPrompt p = MakeChatPrompt(r, Urls(r));
    bodies.push_back(BuildChatBody(p, ChatOptions{"qwen"}, {}));
    instructions.push_back(json(p.instruction).dump());
  }
  std::vector<std::string> prefixes;
  for (size_t i = 0; i < bodies.size(); ++i) {
    size_t at = bodies[i].find(instructions[i]);
    ASSERT_NE(at, std::string::npos);
    prefixes.push_back(bodies[i].substr(0, at));
    EXPECT_NE(prefixes.back().find("data:image/jpeg;base64,"), std::string::npos);
  }
  for (size_t i = 1; i < prefixes.size(); ++i) EXPECT_EQ(prefixes[i], prefixes[0]) << AllAspects()[i];
  // The messages before the instruction are identical as JSON, too.
  auto shared = [](const std::string& b) {
    json j = json::parse(b);
    json parts = j["messages"][1]["content"];
    parts.erase(parts.size() - 1);
    return json{j["messages"][0], parts}.dump();
  };
  for (size_t i = 1; i < bodies.size(); ++i) EXPECT_EQ(shared(bodies[i]), shared(bodies[0]));
}

TEST(BuildChatBody, JointSchemaHasTheFourFields) {
  AnnotationRequest r = Request(AllAspects());
  json body = json::parse(BuildChatBody(MakeChatPrompt(r, Urls(r)), ChatOptions{"q"}, {}));
  const json& schema = body["response_format"]["json_schema"]["schema"];
  EXPECT_EQ(schema["required"], json(AllAspects()));
  EXPECT_EQ(schema["properties"].size(), 4u);
  EXPECT_EQ(body["response_format"]["json_schema"]["name"], "demian_joint");
  std::string instruction = body["messages"][1]["content"].back()["text"];
  for (const auto& a : AllAspects()) EXPECT_NE(instruction.find(a + ": Describe " + a), std::string::npos);
}

TEST(BuildChatBody, CorrectiveRoundAppendsAssistantAndUser) {
  AnnotationRequest r = Request({"arm_pose"});
  auto check = ValidateContent("{\"arm_pose\": \"A. B. C.\"}", {"arm_pose"}, 2);
  std::string fix = CorrectionText(check, {"arm_pose"}, 2);
  EXPECT_EQ(fix, "Your answer was invalid (3 sentences > 2 in 'arm_pose'). Answer again with at most 2 sentences "
                 "per field, as only the JSON object {\"arm_pose\": \"...\"}.");
  json body = json::parse(BuildChatBody(MakeChatPrompt(r, Urls(r)), ChatOptions{"q"}, {{"{\"arm_pose\": \"A. B. C.\"}", fix}}));
  ASSERT_EQ(body["messages"].size(), 4u);
  EXPECT_EQ(body["messages"][2]["role"], "assistant");
  EXPECT_EQ(body["messages"][3]["role"], "user");
  EXPECT_EQ(body["messages"][3]["content"], fix);
}

}  // namespace reply_test
}  // namespace
}  // namespace demian::backend
