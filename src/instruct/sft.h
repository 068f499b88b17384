// sft.h — instructor training data: `demian sft`.
//
// For every episode of the dataset that the store annotated and whose task has rewards (see
// targets.h for the task match and the softmax), one example per chosen segment (the first by
// default, every segment with SegmentPolicy::kAll):
//   input  = three RGB frames of the segment's initial observation (corpus.h InitialFrames),
//            written as JPEG files under DIR/images/, plus the task description;
//   target = the caption of an aspect sampled from softmax(w(task, .)/T) over the top-k aspects
//            (recipe softmax) or the argmax (recipe top1); "" for abstain tasks.
// An example whose sampled aspect has no caption for that segment is dropped and counted
// (`missing_caption`), never replaced by another aspect, so the target frequencies stay those
// of the softmax. Episodes of tasks without rewards are skipped and listed (`unmatched_tasks`).
//
// Recipe dpo: per example, every pair of aspects with captions and w(a) > w(b) strictly gives
// chosen = caption(a), rejected = caption(b) (equal rewards give no preference); for abstain
// tasks chosen = "" and rejected = each caption. length_balance R > 0 keeps a pair only when
// max(len)/min(len) <= R over characters (an empty chosen counts as length 1), the seed's remedy
// for length-confounded pairs.
//
// Files written in DIR (which must be empty or absent):
//   images/*.jpg                 the input frames
//   messages.jsonl               OpenAI-style chat: user content = image_url parts (relative
//                                paths) + text part; assistant content = the target (softmax/top1)
//   examples.jsonl               one line per messages.jsonl line: episode, task, reward_task, aspect
//                                ("" = abstain), abstain, best_aspects (the argmax), captions
//                                (aspect -> text of the segment); for offline evaluation
//   sharegpt.json, dataset_info.json   LLaMA-Factory: messages with "<image>" tokens + images list
//   dpo_trl.jsonl                TRL conversational preference rows (prompt/chosen/rejected/images)
//   dpo_sharegpt.json            LLaMA-Factory ranking rows; dataset_info.json names it (ranking)
//   stats.json                   counts, per-task distribution and target histogram, lengths
//
// The same options and seed give byte-identical files. Ownership: BuildSft opens the store
// (read-only), the rewards and the dataset itself and closes them before returning; the summary
// is an owned value. Thread-safety: one call at a time per DIR.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "instruct/targets.h"

namespace demian::instruct {

enum class Recipe { kSoftmax, kTop1, kDpo };
enum class SegmentPolicy { kFirst, kAll };

struct SftOptions {
  std::string store;
  std::string dataset;   // "" = the dataset root recorded in the store
  std::string rewards;   // rewards.json or a RESULTS file
  std::string task_map;  // optional JSON {results_task: dataset_task_text}
  std::string out;
  TargetOptions target;  // T, k, units (top1 set from the recipe)
  Recipe recipe = Recipe::kSoftmax;
  SegmentPolicy segment_policy = SegmentPolicy::kFirst;
  uint64_t seed = 0;
  double length_balance = 0;  // dpo: 0 = keep every pair
  int frame_width = 0;        // 0 = native
  int frame_height = 0;
  int jpeg_quality = 90;
};

struct SftSummary {
  int64_t examples = 0;  // SFT examples or DPO pairs written
  int64_t abstains = 0;  // examples with an empty target (or empty chosen)
  nlohmann::json stats;  // what stats.json holds
  std::string distribution_table;  // per-task effective target distribution, for the terminal
};

// Errors: those of the store, dataset and rewards; InvalidArgument for a non-empty DIR, bad
// options, or when no episode matched a rewarded task.
Result<SftSummary> BuildSft(const SftOptions& options);

}  // namespace demian::instruct
