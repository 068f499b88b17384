#include "serve/episode.h"

#include <gtest/gtest.h>

namespace demian::serve {
namespace {
namespace episode_test {

using std::chrono::milliseconds;

Clock::time_point T(int ms) { return Clock::time_point() + milliseconds(ms); }

TEST(Episode, AsyncInjectsAtTheFirstRequestAfterTheAnswer) {
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kAsync;
  cfg.replan_steps = 8;
  Episode e(cfg, 1, 0, "open the drawer", T(0));
  auto ask = e.BeginRequest(T(0), std::nullopt);
  ASSERT_TRUE(ask.has_value());
  EXPECT_EQ(ask->task, "open the drawer");
  EXPECT_FALSE(e.MustWait());
  EXPECT_EQ(e.PromptToSend(), "open the drawer");
  e.OnForwarded(T(1));
  e.OnReply(10, std::nullopt);
  EXPECT_FALSE(e.BeginRequest(T(800), std::nullopt).has_value());  // one question per episode
  EXPECT_EQ(e.PromptToSend(), "open the drawer");
  e.OnForwarded(T(801));
  e.OnReply(10, std::nullopt);
  EXPECT_TRUE(e.OnAnswer(ask->ask_id, std::optional<std::string>("Grasp the handle."), T(1870)));
  e.BeginRequest(T(2400), std::nullopt);
  EXPECT_EQ(e.PromptToSend(), "open the drawer Grasp the handle.");
  e.OnForwarded(T(2401));
  ASSERT_TRUE(e.injected_step().has_value());
  EXPECT_EQ(*e.injected_step(), 16);  // two chunks of 8 executed before
  auto m = e.Metrics("disconnect", T(3000));
  EXPECT_EQ(m["injected_request"], 2);
  EXPECT_NEAR(m["instructor_latency_s"].get<double>(), 1.87, 1e-9);
  EXPECT_NEAR(m["injected_wall_s"].get<double>(), 2.401, 1e-9);
  EXPECT_EQ(m["instructor_status"], "ok");
  EXPECT_EQ(m["end"], "disconnect");
}

TEST(Episode, HorizonCountsActionsWithoutReplanSteps) {
  EpisodeConfig cfg;
  Episode e(cfg, 1, 0, "t", T(0));
  auto ask = e.BeginRequest(T(0), std::nullopt);
  e.OnForwarded(T(0));
  e.OnReply(50, std::nullopt);
  e.OnAnswer(ask->ask_id, std::optional<std::string>("x."), T(10));
  e.BeginRequest(T(20), std::nullopt);
  e.OnForwarded(T(20));
  EXPECT_EQ(*e.injected_step(), 50);
}

TEST(Episode, SyncWaitsForTheFirstAnswerOnly) {
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kSync;
  cfg.replan_steps = 5;
  Episode e(cfg, 1, 0, "t", T(0));
  auto ask = e.BeginRequest(T(0), std::nullopt);
  EXPECT_TRUE(e.MustWait());
  e.OnAnswer(ask->ask_id, std::optional<std::string>("Look left."), T(2000));
  EXPECT_FALSE(e.MustWait());
  EXPECT_EQ(e.PromptToSend(), "t Look left.");
  e.OnForwarded(T(2000));
  EXPECT_EQ(*e.injected_step(), 0);
}

TEST(Episode, FailureAndTimeoutKeepTheTaskPrompt) {
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kSync;
  Episode e(cfg, 1, 0, "t", T(0));
  auto ask = e.BeginRequest(T(0), std::nullopt);
  EXPECT_TRUE(e.OnAskTimeout(ask->ask_id, T(10000)));
  EXPECT_FALSE(e.MustWait());
  EXPECT_EQ(e.PromptToSend(), "t");
  EXPECT_FALSE(e.OnAnswer(ask->ask_id, std::optional<std::string>("late."), T(11000)));  // ignored
  EXPECT_EQ(e.PromptToSend(), "t");
  EXPECT_EQ(e.Metrics("x", T(12000))["instructor_status"], "timeout");

  Episode f(cfg, 1, 1, "t", T(0));
  auto q = f.BeginRequest(T(0), std::nullopt);
  f.OnAnswer(q->ask_id, Status::Unavailable("down"), T(5));
  EXPECT_EQ(f.PromptToSend(), "t");
  EXPECT_EQ(f.Metrics("x", T(6))["instructor_status"], "failed");
  // Abstain.
  Episode g(cfg, 1, 2, "t", T(0));
  auto r = g.BeginRequest(T(0), std::nullopt);
  g.OnAnswer(r->ask_id, std::optional<std::string>(), T(5));
  EXPECT_EQ(g.PromptToSend(), "t");
  g.OnForwarded(T(5));
  EXPECT_FALSE(g.injected_step().has_value());
}

TEST(Episode, OffModeNeverAsks) {
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kOff;
  Episode e(cfg, 1, 0, "t", T(0));
  EXPECT_FALSE(e.BeginRequest(T(0), std::nullopt).has_value());
  EXPECT_EQ(e.PromptToSend(), "t");
}

PhaseTable Coffee() {
  auto t = PhaseTable::Parse(R"({"make coffee": ["pick the mug", "place the mug", "press start"]})", "test");
  EXPECT_TRUE(t.ok());
  return *t;
}

TEST(Episode, DynamicSwitchesPhaseOnTheDoneFlag) {
  PhaseTable phases = Coffee();
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kOff;
  cfg.composite = CompositeMode::kDynamic;
  cfg.phases = &phases;
  cfg.trigger.done_key = "done";
  cfg.replan_steps = 4;
  Episode e(cfg, 1, 0, "make coffee", T(0));
  std::vector<std::string> sent;
  std::vector<double> done = {0.1, 0.9, 0.0, 0.6, 1.0, 1.0};
  for (size_t i = 0; i < done.size(); ++i) {
    e.BeginRequest(T(100 * i), std::nullopt);
    sent.push_back(e.PromptToSend());
    e.OnForwarded(T(100 * i));
    e.OnReply(10, done[i]);
  }
  EXPECT_EQ(sent, (std::vector<std::string>{"pick the mug", "pick the mug", "place the mug", "place the mug",
                                            "press start", "press start"}));
  auto m = e.Metrics("disconnect", T(1000));
  EXPECT_EQ(m["phases"]["reached"], 3);
  ASSERT_EQ(m["phases"]["switches"].size(), 2u);
  EXPECT_EQ(m["phases"]["switches"][0]["request"], 2);
  EXPECT_EQ(m["phases"]["switches"][0]["step"], 8);
}

TEST(Episode, DynamicNeedsBothTriggersByDefault) {
  PhaseTable phases = Coffee();
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kOff;
  cfg.composite = CompositeMode::kDynamic;
  cfg.phases = &phases;
  cfg.trigger.done_key = "done";
  cfg.trigger.observation_key = "subgoal_met";
  Episode e(cfg, 1, 0, "make coffee", T(0));
  e.BeginRequest(T(0), std::nullopt);
  e.OnReply(10, 1.0);
  e.BeginRequest(T(1), false);  // done but the condition is not met
  EXPECT_EQ(e.PromptToSend(), "pick the mug");
  e.OnReply(10, 0.0);
  e.BeginRequest(T(2), true);  // condition but not done
  EXPECT_EQ(e.PromptToSend(), "pick the mug");
  e.OnReply(10, 1.0);
  e.BeginRequest(T(3), true);
  EXPECT_EQ(e.PromptToSend(), "place the mug");

  cfg.trigger.require_all = false;
  Episode f(cfg, 1, 1, "make coffee", T(0));
  f.BeginRequest(T(0), std::nullopt);
  f.OnReply(10, 0.0);
  f.BeginRequest(T(1), true);
  EXPECT_EQ(f.PromptToSend(), "place the mug");
}

TEST(Episode, FixKeepsTheCompositeDescription) {
  PhaseTable phases = Coffee();
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kOff;
  cfg.composite = CompositeMode::kFix;
  cfg.phases = &phases;
  cfg.trigger.done_key = "done";
  Episode e(cfg, 1, 0, "make coffee", T(0));
  e.BeginRequest(T(0), std::nullopt);
  e.OnReply(10, 1.0);
  e.BeginRequest(T(1), std::nullopt);
  EXPECT_EQ(e.PromptToSend(), "make coffee");
  EXPECT_EQ(e.Metrics("x", T(2))["phases"]["reached"], 2);  // the phase is still tracked
}

TEST(Episode, DynamicInstructorAsksPerPhaseAndUsesTheAnswerAsThePrompt) {
  PhaseTable phases = Coffee();
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kAsync;
  cfg.composite = CompositeMode::kDynamicInstructor;
  cfg.phases = &phases;
  cfg.trigger.done_key = "done";
  Episode e(cfg, 1, 0, "make coffee", T(0));
  auto q0 = e.BeginRequest(T(0), std::nullopt);
  ASSERT_TRUE(q0.has_value());
  EXPECT_EQ(q0->task, "make coffee");
  EXPECT_EQ(q0->phase, 0);
  EXPECT_EQ(q0->phase_count, 3);
  EXPECT_EQ(e.PromptToSend(), "make coffee");  // until the answer arrives
  e.OnAnswer(q0->ask_id, std::optional<std::string>("Pick up the mug from the cabinet."), T(10));
  e.OnReply(10, 0.0);
  EXPECT_FALSE(e.BeginRequest(T(20), std::nullopt).has_value());
  EXPECT_EQ(e.PromptToSend(), "Pick up the mug from the cabinet.");
  e.OnReply(10, 1.0);
  auto q1 = e.BeginRequest(T(30), std::nullopt);
  ASSERT_TRUE(q1.has_value());
  EXPECT_EQ(q1->phase, 1);
  EXPECT_EQ(e.PromptToSend(), "make coffee");  // phase 1's answer is not there yet
  // A late answer for phase 0 does not leak into phase 1.
  EXPECT_FALSE(e.OnAnswer(q0->ask_id, std::optional<std::string>("stale."), T(31)));
  e.OnAnswer(q1->ask_id, std::optional<std::string>("Place it under the dispenser."), T(40));
  EXPECT_EQ(e.PromptToSend(), "Place it under the dispenser.");
}

TEST(Episode, DynamicWithInstructorAsksAboutTheAtomicInstruction) {
  PhaseTable phases = Coffee();
  EpisodeConfig cfg;
  cfg.mode = InjectionMode::kAsync;
  cfg.composite = CompositeMode::kDynamic;
  cfg.phases = &phases;
  cfg.trigger.observation_key = "ok";
  Episode e(cfg, 1, 0, "make coffee", T(0));
  auto q0 = e.BeginRequest(T(0), std::nullopt);
  EXPECT_EQ(q0->task, "pick the mug");
  e.OnAnswer(q0->ask_id, std::optional<std::string>("Reach up."), T(1));
  e.OnReply(10, std::nullopt);
  e.BeginRequest(T(2), false);
  EXPECT_EQ(e.PromptToSend(), "pick the mug Reach up.");
  e.OnReply(10, std::nullopt);
  auto q1 = e.BeginRequest(T(3), true);
  ASSERT_TRUE(q1.has_value());
  EXPECT_EQ(q1->task, "place the mug");
  EXPECT_EQ(e.PromptToSend(), "place the mug");
}

TEST(Episode, PhaseTableErrors) {
  EXPECT_FALSE(PhaseTable::Parse("[1]", "f").ok());
  EXPECT_FALSE(PhaseTable::Parse(R"({"a": "b"})", "f").ok());
  EXPECT_FALSE(PhaseTable::Parse(R"({"a": []})", "f").ok());
  EXPECT_FALSE(PhaseTable::Parse(R"({"a": [""]})", "f").ok());
  auto missing = PhaseTable::Load("/nonexistent/phases.json");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("/nonexistent/phases.json"), std::string::npos);
}

}  // namespace episode_test
}  // namespace
}  // namespace demian::serve
