// harness.h — `demian eval`: closed-loop evaluation of an openpi policy on the sample suite.
//
// The harness is the robot side of openpi's protocol (rollout/protocol.h). For every episode of
// every selected task it builds the layout from (seed, episode), connects to the policy (one
// websocket connection per episode), and loops: render both cameras, send the observation, run
// the first min(horizon, replan_steps) actions of the reply one control step each, check the
// task's success predicate after every step; the episode ends at success or at the step limit.
// Episodes run on `jobs` worker threads, each with its own simulator, renderer (an OSMesa
// context per thread) and connection.
//
// Conditions (how the prompt is formed; the `condition` column of the results):
//   baseline             the task text
//   fixed:ASPECT         task + " " + the ASPECT annotation of this episode's expert run
//                        (ground_truth.h); the results condition is ASPECT
//   random               as fixed: with one aspect drawn per episode; results condition "random"
//   instructor           the task text, sent to `demian serve --mode async --instructor embedded`
//                        (or any proxy) that appends its annotation; results condition "instructor"
//   fix, dynamic, dynamic-instructor
//                        composite tasks: the composite text, sent to `demian serve --composite
//                        MODE --phases (suite phases) --trigger-key demian/subgoal_done`; the
//                        observation carries demian/subgoal_done; results condition
//                        LABEL-MODE (label default "baseline", e.g. baseline-dynamic)
// `condition` may list several, comma-separated (e.g. "baseline,fixed:physical_motion,
// fixed:scene_composition,fixed:arm_pose,fixed:reasoning": the rows `demian rewards` needs, in
// one run against one policy); each runs every selected task of its kind (a --tasks name of the
// other kind is skipped when another listed condition takes it). Conditions that need a
// different --policy (instructor, composite modes through `demian serve`) are added to the same
// results with `append`.
//
// Outputs (written as episodes finish, so an interrupted run keeps what is done; rewritten in
// (condition, task, seed, episode) order at the end, after the rows kept by `append`):
//   OUT (CSV)     task, condition, seed, episode, success, phases_reached, steps — the
//                 per-episode shape of results/results.h, read by `demian rewards` and `report`
//   OUT.jsonl     (OUT with its extension replaced) one object per episode: task, task_name,
//                 condition, seed, episode, success, phases, phases_reached, steps, step_limit,
//                 prompts [{step, prompt}] (each prompt the policy saw and the control step it
//                 took effect; the policy's echo "demian/prompt" or "demian_fake/prompt" when it
//                 sends one, else what the harness sent), wall_s, requests, latency_ms {mean,
//                 p50, max}, render_s, physics_s, error, attempts
//   OUT.attention.json  with `attention_at` >= 0: {"attention_at", "policy", "episodes": [{task,
//                 task_name, condition, seed, episode, step (the control step of the request),
//                 prompt (as the policy echoed it), success, attention: {tokens, kinds, layers,
//                 heads, mean [tokens], per_head [layers][heads][tokens]} or null when the policy
//                 sent none}]} in (condition, task, seed, episode) order; results/attention.h reads it
//   RECORD/       with `record_dir`: <id>.mp4 (front camera, every control step), <id>.json
//                 (prompts with steps, outcome) and index.html listing every episode of OUT.jsonl;
//                 <id> = <task name>_<condition>_s<seed>_e<episode, 3 digits>
//
// Failures: a policy that cannot be reached, drops, answers with an error, sends actions that do
// not decode, or takes longer than `timeout` for one reply fails that attempt with the reason;
// the episode is retried once (`retries`) from its start, then recorded as a failure (success
// 0, "error" set). A `stop` flag that becomes true (Ctrl-C) aborts the running episodes (not
// recorded) and ends the run with what is done.
//
// Thread-safety: RunEvaluation is reentrant; it starts and joins its own threads.
// Errors: InvalidArgument (bad options, unknown task or condition), NotFound (suite), Io (output
// files), Unavailable (OSMesa); per-episode failures are results, not errors.
#pragma once

#include <atomic>
#include <chrono>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::rollout {

struct EvalOptions {
  std::string policy;                 // ws://HOST:PORT
  std::string suite = "sample";
  std::vector<std::string> tasks;     // names or texts; empty = every task of the condition's kind
  int seeds = 0;                      // 0 = the suite's default (5)
  int first_seed = 0;                 // layout seeds first_seed .. first_seed + seeds - 1
  // The training layouts instead of the evaluation stream: seed S, episode e of the k-th of the K
  // selected atomic tasks gets the layout of episode e*K + k of `demian sample --seed S --tasks
  // (the same tasks, in the same order)` (every atomic task when --tasks is empty, as in sample).
  // A diagnostic (does the policy reproduce its own demonstrations?); test results use the
  // evaluation stream.
  bool training_layouts = false;
  int episodes = 0;                   // per seed; 0 = the suite's default (20)
  std::string condition = "baseline";  // one condition or a comma-separated list
  std::string label = "baseline";     // composite conditions: results condition LABEL-MODE
  std::string out;                    // results CSV
  bool append = false;                // keep the rows an earlier run wrote to `out` (other conditions)
  std::string record_dir;             // "" = no recording
  int jobs = 0;                       // 0 = the core count
  bool privileged = false;
  int width = 128, height = 128;      // both cameras
  int replan_steps = 8;
  int step_limit = 0;                 // 0 = each task's own
  int fps = 20;
  std::chrono::milliseconds timeout{60000};  // per reply (and per connect)
  int retries = 1;
  // >= 0: the first request at or after this control step of every episode asks for the action
  // expert's attention (protocol.h kAttentionKey); the replies' attention goes to
  // OUT.attention.json. -1 = never.
  int attention_at = -1;
  const std::atomic<bool>* stop = nullptr;
};

// Time per control step, summed over the run.
struct EvalTiming {
  int64_t steps = 0;
  int64_t requests = 0;
  double render_s = 0;
  double physics_s = 0;
  double policy_s = 0;
};

struct EvalSummary {
  int64_t episodes = 0;  // recorded
  int64_t failures_with_error = 0;
  bool interrupted = false;
  double wall_s = 0;
  EvalTiming timing;
  std::string csv, jsonl;
  std::string attention;  // OUT.attention.json when attention_at >= 0
  // {"condition": {"task text": {"successes", "trials", "sr", "phase_sr": [...] (composite)}}},
  // this run's conditions only (not the rows kept by `append`).
  nlohmann::ordered_json per_condition;
  nlohmann::ordered_json per_task;  // per_condition of the first condition

  nlohmann::ordered_json ToJson() const;
};

Result<EvalSummary> RunEvaluation(const EvalOptions& options);

}  // namespace demian::rollout
