// reference_policy.h — the two reference policies of `demian eval` and the websocket server that
// serves any per-connection policy over openpi's protocol (rollout/protocol.h).
//
// Scripted expert: reads "observation/privileged" (object positions; the harness sends it only
// with --privileged) and the prompt. It follows the atomic task whose text occurs earliest in
// the prompt (so "task + annotation" prompts work, and a composite description makes it do only
// the first subgoal: the expert follows the current prompt, it does not plan composites). When
// that task changes it plans anew from the measured end-effector with the sample generator's
// controller (sample::MakePlan), so its actions are those of the demonstrations. It returns
// `horizon` rows per request, assumes `replan_steps` of them were executed, and sets "done" once
// its plan has run out. A prompt naming no task holds the gripper where it is.
//
// Random policy: per request one target drawn uniformly above the table (x 0.2..0.7, y -0.4..0.4,
// z 0.05..0.30 m) and a random gripper command, repeated over the chunk. It never descends to
// the button, so it stays near 0% on every task.
//
// Replay policy (a diagnostic of the action path from `demian sample` to `demian eval`): serves
// the recorded `action` rows of a demonstration dataset open loop. On an episode's first request
// it picks the demonstration of the prompt's task (MatchPrompt) whose first `observation.state`
// end-effector position is nearest the observed one (the home position is jittered per layout, so
// it identifies the layout); it fails the request when none is within 1 mm, i.e. when the harness
// did not lay out a demonstration's episode (demian eval --training-layouts does). It then
// returns rows t .. t+horizon-1 of that demonstration (the last row repeated past its end),
// advancing t by `replan_steps` per request, and sets "done" once the rows run out. On the
// demonstration's own layout this reproduces the recorded episode, so it must succeed.
//
// All three are sessions of serve::OpenpiServer (one per connection), which speaks openpi's protocol;
// ReferenceServerOptions gives it their metadata frame.
//
// Thread-safety: a session is used by one thread. Errors: InvalidArgument for an observation a
// session cannot act on (the expert without the privileged key), sent as openpi errors.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rollout/protocol.h"

#include "sample/tasks.h"
#include "serve/openpi_server.h"

namespace demian::rollout {

using PolicySession = serve::OpenpiSession;

struct ExpertOptions {
  int horizon = 10;
  int replan_steps = 8;  // rows the client executes per request (demian eval: 8)
  int fps = 20;          // control rate of the harness
};
std::unique_ptr<PolicySession> MakeExpertSession(const sample::TaskSuite& suite, const ExpertOptions& options);
std::unique_ptr<PolicySession> MakeRandomSession(uint64_t seed, int horizon);

struct ReplayEpisode {
  int64_t index = 0;               // dataset episode index
  int task = -1;                   // atomic task of the suite
  std::array<double, 3> start{};   // observation.state x, y, z of frame 0
  std::vector<Action> actions;     // per frame
};
// Every episode of a LeRobot dataset written by `demian sample` (state and action of 4 columns).
// Errors: those of dataset::Dataset::Open/ReadFrames; InvalidArgument for an episode whose task
// the suite does not know or whose state/action has fewer than 4 columns.
Result<std::vector<ReplayEpisode>> LoadReplayEpisodes(const sample::TaskSuite& suite, const std::string& dataset);
// `episodes` must outlive the session.
std::unique_ptr<PolicySession> MakeReplaySession(const sample::TaskSuite& suite,
                                                 const std::vector<ReplayEpisode>& episodes, const ExpertOptions& options);

// The atomic task whose text occurs earliest in `prompt` (ties: the longest text), or -1.
int MatchPrompt(const sample::TaskSuite& suite, const std::string& prompt);

// Server options for a reference policy: metadata frame {"policy": name}, errors signed `name`.
serve::OpenpiServerOptions ReferenceServerOptions(const std::string& name);

}  // namespace demian::rollout
