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
// Both are sessions of serve::OpenpiServer (one per connection), which speaks openpi's protocol;
// ReferenceServerOptions gives it their metadata frame.
//
// Thread-safety: a session is used by one thread. Errors: InvalidArgument for an observation a
// session cannot act on (the expert without the privileged key), sent as openpi errors.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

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

// The atomic task whose text occurs earliest in `prompt` (ties: the longest text), or -1.
int MatchPrompt(const sample::TaskSuite& suite, const std::string& prompt);

// Server options for a reference policy: metadata frame {"policy": name}, errors signed `name`.
serve::OpenpiServerOptions ReferenceServerOptions(const std::string& name);

}  // namespace demian::rollout
