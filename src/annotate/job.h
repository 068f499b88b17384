// job.h — the annotation job: dataset -> segments -> requests -> backend -> store.
//
// RunAnnotateJob opens the dataset and works through its episodes in blocks of consecutive
// episodes holding ~`block_segments` (8192) segments of this shard: it segments the block's
// episodes, keeps this shard's segments (a deterministic hash partition of segment ids; with
// --limit N the first N of them in dataset order), writes their segment rows, skips (segment,
// aspect) pairs the store already holds for this backend/model/prompt (asking the store about
// the block's segments only), and submits the rest to the backend episode by episode: per
// episode it reads the numeric columns once and, if the backend looks at pixels, samples every
// segment's frames in one forward decoding pass; then the next block. The progress total grows
// as blocks are planned (shown with a '+' until the last one); the summary's counts cover the
// whole run. A segmentation error stops the run at that episode, after the blocks before it
// were annotated and committed. Completed annotations go to a
// single writer thread that commits in groups (one transaction per group): it waits until
// `commit_ms` (250) have passed since the first queued reply (or 4096 rows are queued), then
// commits everything queued. A SIGKILL loses at most the annotations not yet committed: the
// `concurrency` HTTP requests, the replies of the last `commit_ms` and the group being
// committed; never a committed row.
// (A commit costs ~1.5–5 ms of CPU whatever its size, mostly DuckDB's transaction and WAL work:
// with a 20 ms window a fast server made it 1.7 ms of client CPU per call, with 250 ms 0.7 ms.)
// A rerun redoes exactly those.
//
// Memory: one block's segments, plan and labels, and at most `max_episodes_in_flight` episodes'
// columns and frames, are alive at once; what still grows with the corpus is the dataset's
// episode list (Dataset::episodes()) and the store's DuckDB memory while it is written, of which
// the primary-key index is a part (docs/performance.md).
//
// Thread-safety: one job per store at a time (DuckDB locks the store file against a second
// process; the error says so).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "annotate/prompts.h"
#include "backend/backend.h"
#include "dataset/dataset.h"
#include "common/cpu_stages.h"
#include "common/status.h"
#include "segment/segment.h"

namespace demian::annotate {

struct JobOptions {
  std::string dataset;
  std::string store;
  std::vector<std::string> aspects = backend::AllAspects();
  std::string prompts;  // "" = by format: egocentric for EgoVerse, robot otherwise
  PromptLayout prompt_layout = PromptLayout::kShared;  // prompts.h
  int frames = 10;
  std::string camera;   // "" = the first present camera
  int frame_width = 0;  // 0 = native size
  int frame_height = 0;
  segment::Strategy strategy = segment::Strategy::kLabels;
  std::string embodiment;  // "" = resolve from the dataset
  dataset::OpenOptions open;  // --state-key / --action-key
  int max_sentences = 2;
  bool joint = false;  // one call per segment with all aspects
  int shard_index = 0;
  int shard_count = 1;
  bool retry_failed = false;
  int max_episodes_in_flight = 8;
  bool progress = true;
  int64_t limit_segments = -1;  // annotate at most this many segments (after sharding); -1 = all
  // Segments of this shard per block (a block ends after the episode that reaches it): a
  // block's segments, plan and labels are what the job holds, and each block costs one scan of
  // the store's annotations for its done keys.
  int64_t block_segments = 8192;
  // Group-commit window (above): what a kill may lose against the commits' CPU.
  int64_t commit_ms = 250;
};

struct JobSummary {
  int64_t segments_total = 0;  // in the dataset (every episode is segmented, --limit or not)
  int64_t segments_shard = 0;  // in this shard (at most --limit)
  int64_t planned = 0;         // annotations to do this run
  int64_t skipped = 0;         // already in the store
  int64_t ok = 0, failed = 0, unavailable = 0, abstained = 0;
  int64_t calls = 0;
  int64_t tokens_in = 0, tokens_out = 0, tokens_cached = 0;
  int64_t grounding_checked = 0, grounding_consistent = 0, grounding_contradicted = 0;
  double flops = 0, dollars = 0;
  double wall_seconds = 0;
  double cpu_seconds = 0;  // user + sys of the whole process when the job ended
  std::array<double, kCpuStageCount> cpu_stage_seconds{};  // per CpuStage (common/cpu_stages.h)
  double ffmpeg_load_cpu_seconds = 0;  // loading FFmpeg's libraries (video/ffmpeg_loader.h); part of decode
  std::string prompts;  // the prompt set used
};

// Shard membership of a segment id: hash(segment_id) mod count == index.
bool InShard(const std::string& segment_id, int index, int count);

// Parses "I/N" (0 <= I < N).
Status ParseShard(const std::string& text, int* index, int* count);

Result<JobSummary> RunAnnotateJob(const JobOptions& options, backend::Backend& backend);

// The summary as one JSON object (printed by the CLI on stdout).
std::string SummaryJson(const JobSummary& s);

}  // namespace demian::annotate
