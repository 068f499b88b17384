// instructor.h — the embedded instructor: a CPU retrieval instructor that needs no weights.
//
// Given a task description and up to three RGB frames of the initial observation it answers in
// two steps:
//   1. Aspect. The task is resolved to a reward-table row: through the TaskMatcher (task map,
//      exact, case-insensitive), else — an unseen task — the known task whose description is most
//      similar by TF-IDF cosine over word unigrams and bigrams (lower-cased alphanumeric words;
//      idf = log(1 + N / df) over the known tasks' descriptions). A row marked abstain gives no
//      annotation. Otherwise the aspect is argmax w(task, .) (ties: canonical aspect order), or,
//      with `sample`, drawn from the SFT softmax (targets.h) with a generator seeded from (seed,
//      task text), so the same question always gets the same answer.
//   2. Caption. Among the indexed training segments of that task (the first segment of each
//      annotated episode) that have a caption of the aspect, the one whose initial frames are most
//      similar to the query's. Image embedding: each frame is shrunk to an 8x8 RGB thumbnail
//      (box average over equal cells), the thumbnails of up to three frames are concatenated
//      (missing frames repeat the last), the mean is subtracted and the vector L2-normalised;
//      similarity is the dot product (cosine). Without query frames the first entry is used. If
//      no segment of the task has the aspect, the next aspect by w that has one is used (said in
//      `reason`).
//
// Index: built from a store and the dataset its segments came from (frames decoded once, their
// embeddings cached beside the store: embedding_cache.h), or from entries given directly (tests,
// benchmarks). Ask is O(#segments of the task * 192) plus O(#known tasks) for unseen tasks.
//
// Thread-safety: after construction all const methods may be called concurrently.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/image.h"
#include "common/status.h"
#include "instruct/targets.h"
#include "results/rewards.h"

namespace demian::instruct {

inline constexpr int kThumbSide = 8;
inline constexpr int kEmbeddingDim = 3 * kThumbSide * kThumbSide * 3;  // 3 frames x 8x8 x RGB

// The embedding described above; empty input gives an empty vector.
std::vector<float> EmbedFrames(const std::vector<Image>& frames);

struct IndexEntry {
  std::string task;        // dataset task description
  int64_t episode = 0;
  std::string segment_id;
  std::map<std::string, std::string> captions;  // aspect -> text
  std::vector<float> embedding;                 // kEmbeddingDim values, or empty
};

struct InstructorOptions {
  std::string task_map;    // optional, see targets.h
  bool sample = false;     // draw the aspect from the softmax instead of argmax
  TargetOptions target;    // used when sample
  uint64_t seed = 0;
  // Build(): where the frame embeddings are cached (embedding_cache.h); "" = `<store>.embeddings`,
  // "none" = always decode the frames.
  std::string embedding_cache;
};

struct Answer {
  std::optional<std::string> text;  // nullopt = abstain
  std::string aspect;               // "" on abstain
  std::string reward_task;          // the reward-table row used ("" when none)
  double task_similarity = 1.0;     // 1 for a matched task; TF-IDF cosine for an unseen one
  std::string segment_id;           // the segment whose caption is returned
  int64_t episode = -1;
  double image_similarity = 0;
  std::string reason;               // one line for --explain
};

// What Ask may leave out (leave-one-out evaluation).
struct Exclusion {
  int64_t episode = -1;          // this episode's entries (of the same task) are not retrieved
  bool task_rewards = false;     // the query task's reward row is hidden: it is treated as unseen
};

class EmbeddedInstructor {
 public:
  // Reads the store's segments for the dataset at `dataset_root` ("" = the root recorded in the
  // store) and decodes the initial frames of each annotated episode's first segment.
  static Result<EmbeddedInstructor> Build(const std::string& store_path, const std::string& dataset_root,
                                          results::RewardTable rewards, const InstructorOptions& options);
  static Result<EmbeddedInstructor> FromEntries(std::vector<IndexEntry> entries, results::RewardTable rewards,
                                                const InstructorOptions& options);

  EmbeddedInstructor(EmbeddedInstructor&&) noexcept;
  EmbeddedInstructor& operator=(EmbeddedInstructor&&) noexcept;
  ~EmbeddedInstructor();

  // Errors: InvalidArgument for an empty task or images of inconsistent size (width x height x 3
  // != bytes); NotFound when no known task exists at all.
  Result<Answer> Ask(const std::string& task, const std::vector<Image>& images, const Exclusion& ex = {}) const;
  // The store's caption of `aspect` for the task (nearest segment by frames): the fixed-aspect
  // ground-truth injection. nullopt text when the task has no caption of that aspect.
  Result<Answer> AskFixed(const std::string& task, const std::vector<Image>& images, const std::string& aspect) const;
  // Ask with a precomputed query embedding (benchmarks; Ask embeds then calls this).
  Result<Answer> AskEmbedded(const std::string& task, const std::vector<float>& embedding,
                             const Exclusion& ex = {}) const;

  // The atomic task of phase `phase` (0-based) of a composite task description, decomposed by
  // the indexed tasks' descriptions: those found in `composite` (case-insensitive, at word
  // boundaries, the longest first where two overlap), in the order they occur there; returned
  // in the dataset's spelling, which is what a policy trained on it read. nullopt when the
  // decomposition does not give exactly `phase_count` tasks or `phase` is out of range.
  // "open the drawer, then press the button" -> {"open the drawer", "press the button"}.
  std::optional<std::string> PhaseTask(const std::string& composite, int phase, int phase_count) const;

  const std::vector<IndexEntry>& entries() const;
  const results::RewardTable& rewards() const;
  // The reward row a dataset task maps to, or nullptr (no text similarity).
  const results::TaskRewards* MatchedRewards(const std::string& task) const;

 private:
  struct Impl;
  explicit EmbeddedInstructor(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Leave-one-episode-out evaluation over the index (see docs/instructor.md).
struct EvaluationReport {
  int64_t queries = 0;               // index entries whose task has rewards
  int64_t oracle_agree = 0;          // chosen condition (aspect, or baseline when abstaining) in the oracle set
  int64_t abstained = 0;
  int64_t abstained_correctly = 0;   // ... on a task of the abstain set
  int64_t should_abstain = 0;        // queries on abstain-set tasks
  int64_t caption_same_task = 0;     // answers that returned a caption (always of the query's task)
  // The same queries with the task's own reward row hidden (unseen-task generalisation).
  int64_t unseen_oracle_agree = 0;
  double latency_p50_ms = 0;
  double latency_p99_ms = 0;
  nlohmann::json ToJson() const;
};
Result<EvaluationReport> Evaluate(const EmbeddedInstructor& instructor);

}  // namespace demian::instruct
