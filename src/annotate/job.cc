#include "annotate/job.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include <pthread.h>

#include <nlohmann/json.hpp>

#include "annotate/context.h"
#include "annotate/cost.h"
#include "annotate/grounding.h"
#include "annotate/progress.h"
#include "annotate/prompts.h"
#include "common/cpu_stages.h"
#include "common/hash.h"
#include "common/log.h"
#include "dataset/embodiment.h"
#include "store/store.h"
#include "video/ffmpeg_loader.h"
#include "video/frames.h"

namespace demian::annotate {

bool InShard(const std::string& segment_id, int index, int count) {
  if (count <= 1) return true;
  return Fnv1a64(segment_id) % static_cast<uint64_t>(count) == static_cast<uint64_t>(index);
}

Status ParseShard(const std::string& text, int* index, int* count) {
  auto slash = text.find('/');
  try {
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    size_t a = 0, b = 0;
    *index = std::stoi(text.substr(0, slash), &a);
    *count = std::stoi(text.substr(slash + 1), &b);
    if (a != slash || b != text.size() - slash - 1) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    return Status::InvalidArgument("--shard must be I/N (e.g. 0/4), got '" + text + "'");
  }
  if (*count < 1 || *index < 0 || *index >= *count)
    return Status::InvalidArgument("--shard I/N needs 0 <= I < N, got '" + text + "'");
  return Status::Ok();
}

namespace {

// Completed annotations, committed by one thread in groups (group commit): the writer waits
// until kGroupCommitRows rows are queued or the oldest queued row is `window` old, then
// commits everything queued as one PutAnnotations (one transaction). A process killed at any
// moment loses only the rows not yet committed: the replies of the last `window` plus the
// batch being committed; never a committed row (see store.h).
constexpr size_t kGroupCommitRows = 4096;

class Writer {
 public:
  Writer(store::Store* store, std::chrono::milliseconds window)
      : store_(store), window_(window), thread_([this] { Loop(); }) {}
  ~Writer() { (void)Stop(); }

  void Push(std::vector<store::AnnotationRow> rows) {
    std::lock_guard<std::mutex> lock(mu_);
    if (queue_.empty()) oldest_ = std::chrono::steady_clock::now();
    for (auto& r : rows) queue_.push_back(std::move(r));
    if (queue_.size() >= kGroupCommitRows) cv_.notify_one();
    else if (queue_.size() == rows.size()) cv_.notify_one();  // the first row starts the window
  }

  // Flushes everything pushed so far and ends the thread; returns the first write error.
  Status Stop() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopped_) return error_;
      stopping_ = true;
      cv_.notify_one();
    }
    if (thread_.joinable()) thread_.join();
    std::lock_guard<std::mutex> lock(mu_);
    stopped_ = true;
    return error_;
  }

  int64_t committed() const { return committed_.load(); }

 private:
  void Loop() {
    pthread_setname_np(pthread_self(), "demian-writer");  // in top -H, perf, gdb
    while (true) {
      std::vector<store::AnnotationRow> batch;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        if (queue_.empty() && stopping_) return;
        cv_.wait_until(lock, oldest_ + window_,
                       [&] { return stopping_ || queue_.size() >= kGroupCommitRows; });
        batch.assign(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.end()));
        queue_.clear();
      }
      const auto c0 = std::chrono::steady_clock::now();
      ScopedCpu cpu(CpuStage::kStore);
      Status s = store_->PutAnnotations(batch);
      spdlog::debug("writer: committed {} rows in {:.1f} ms", batch.size(),
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count());
      if (!s.ok()) {
        std::lock_guard<std::mutex> lock(mu_);
        if (error_.ok()) error_ = s.WithContext("writing annotations to " + store_->path());
        spdlog::error("{}", s.ToString());
      } else {
        committed_ += static_cast<int64_t>(batch.size());
      }
    }
  }

  store::Store* store_;
  const std::chrono::milliseconds window_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<store::AnnotationRow> queue_;
  std::chrono::steady_clock::time_point oldest_;
  bool stopping_ = false, stopped_ = false;
  Status error_;
  std::atomic<int64_t> committed_{0};
  std::thread thread_;
};

// Limits how many episodes' data are alive at once.
class Slots {
 public:
  explicit Slots(int n) : free_(n) {}
  void Acquire() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return free_ > 0; });
    --free_;
  }
  void Release() {
    std::lock_guard<std::mutex> lock(mu_);
    ++free_;
    cv_.notify_one();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int free_;
};

// Everything the requests of one episode point into; freed when its last reply arrives.
struct EpisodeWork {
  dataset::FrameData frames;
  std::optional<dataset::EpisodeMeta> meta;
  std::vector<segment::Segment> segments;  // pending segments of this episode (stable addresses)
  std::vector<std::shared_ptr<const std::vector<std::string>>> jpegs;  // per pending segment
  std::vector<std::string> episode_labels;
  std::atomic<int> outstanding{0};
  Slots* slots = nullptr;
  ~EpisodeWork() {
    if (slots) slots->Release();
  }
};

struct Tally {
  std::mutex mu;
  JobSummary s;
  ProgressCounters progress;
};

const std::string& Lookup(const std::map<std::string, std::string>& m, const std::string& key) {
  static const std::string kEmpty;
  auto it = m.find(key);
  return it == m.end() ? kEmpty : it->second;
}

// One episode's pending work: (segment, aspects still to do) in dataset order.
// Segments point into the block's segments (alive while the block is submitted): a plan holds
// no copies.
using EpisodeItems = std::vector<std::pair<const segment::Segment*, std::vector<std::string>>>;
// Per episode with pending work: its position in Dataset::episodes() and its items.
using Plan = std::vector<std::pair<size_t, EpisodeItems>>;

// A block of consecutive episodes: this shard's segments of them (within --limit), in dataset
// order, and for each episode holding one of them its position in Dataset::episodes() and the
// labels of all its segments (every shard's: the context names the neighbours).
struct Block {
  std::vector<segment::Segment> segments;
  std::map<int64_t, std::pair<size_t, std::vector<std::string>>> episodes;  // episode index -> (pos, labels)
};

Status CheckOptions(const JobOptions& o) {
  if (o.aspects.empty()) return Status::InvalidArgument("--aspects is empty");
  for (const auto& a : o.aspects) {
    bool known = false;
    for (const auto& k : backend::AllAspects()) known = known || k == a;
    if (!known)
      return Status::InvalidArgument("unknown aspect '" + a +
                                     "' (use physical_motion, scene_composition, arm_pose, reasoning)");
  }
  if (o.frames < 1 || o.frames > 64) return Status::InvalidArgument("--frames must be between 1 and 64");
  if (o.max_sentences < 1) return Status::InvalidArgument("--max-sentences must be at least 1");
  if (o.block_segments < 1) return Status::InvalidArgument("--block-segments must be at least 1");
  if (o.commit_ms < 1) return Status::InvalidArgument("--commit-ms must be at least 1");
  return Status::Ok();
}

// The camera a pixel backend looks at: --camera, else the first present one; "" when the
// backend needs no frames.
Result<std::string> ChooseCamera(const JobOptions& o, const dataset::Info& info, const backend::Backend& be) {
  std::string camera = o.camera;
  if (!be.needs_frames()) return camera;
  if (camera.empty()) {
    for (const auto& c : info.cameras)
      if (c.present) return c.key;
    return Status::NotFound(info.root + ": the dataset has no camera files, so a VLM has nothing to look at; "
                            "use --backend kinematic");
  }
  for (const auto& c : info.cameras)
    if (c.key == camera) return camera;
  return Status::NotFound(info.root + ": no camera '" + camera + "' (see demian inspect)");
}

// Pending aspects per segment of a block, grouped by episode in dataset order; counts
// planned/skipped.
Plan MakePlan(const Block& block, const std::vector<std::string>& aspects,
              const std::set<std::pair<std::string, std::string>>& done, JobSummary& sum) {
  Plan plan;
  int64_t episode = -1;
  for (const auto& s : block.segments) {
    std::vector<std::string> todo;
    for (const auto& a : aspects) {
      if (done.count({s.id, a})) sum.skipped++;
      else todo.push_back(a);
    }
    if (todo.empty()) continue;
    sum.planned += static_cast<int64_t>(todo.size());
    if (plan.empty() || episode != s.episode) {
      plan.push_back({block.episodes.at(s.episode).first, {}});
      episode = s.episode;
    }
    plan.back().second.push_back({&s, std::move(todo)});
  }
  return plan;
}

// Turns replies into store rows, tallies them and hands them to the writer. Thread-safe (the
// backend calls it from its own threads).
class Recorder {
 public:
  Recorder(const backend::Backend& be, const PromptSet& prompts, const dataset::Embodiment& embodiment,
           const ModelInfo* model_info, Tally& tally, Progress& progress, Writer& writer)
      : be_(be), prompts_(prompts), embodiment_(embodiment), model_info_(model_info), tally_(tally),
        progress_(progress), writer_(writer) {}

  void Record(const segment::Segment& seg, const std::vector<std::string>& aspects,
              const backend::AnnotationReply& reply, const EpisodeWork* work) {
    std::vector<store::AnnotationRow> rows = Rows(seg, aspects, reply, work);
    Count(reply, rows);
    writer_.Push(std::move(rows));
  }

  // Every item of an episode failed for `why` (no call made).
  void FailAll(const EpisodeItems& items, const Status& why) {
    for (const auto& [seg, aspects] : items) {
      backend::AnnotationReply reply;
      reply.attempts = 0;
      for (const auto& a : aspects) reply.results[a] = {backend::AnnotationStatus::kFailed, "", why.ToString()};
      Record(*seg, aspects, reply, nullptr);
    }
  }

 private:
  std::vector<store::AnnotationRow> Rows(const segment::Segment& seg, const std::vector<std::string>& aspects,
                                         const backend::AnnotationReply& reply, const EpisodeWork* work) const {
    std::vector<store::AnnotationRow> rows;
    for (const auto& a : aspects) {
      store::AnnotationRow r;
      r.segment_id = seg.id;
      r.aspect = a;
      r.backend = be_.name();
      r.model = be_.model();
      r.prompt_hash = Lookup(prompts_.aspect_hash, a);
      auto it = reply.results.find(a);
      if (it == reply.results.end()) {
        r.status = "failed";
        r.error = "backend returned no result for this aspect";
      } else {
        r.status = backend::StatusName(it->second.status);
        r.text = it->second.text;
        r.error = it->second.error;
      }
      // Tokens belong to the call; in joint mode they are charged to the first aspect only, so
      // sums over the table stay equal to what the server billed.
      bool first = a == aspects.front();
      r.tokens_in = first ? reply.tokens_in : 0;
      r.tokens_out = first ? reply.tokens_out : 0;
      r.tokens_cached = first ? reply.tokens_cached : std::optional<int64_t>(0);
      if (!first && !reply.tokens_cached) r.tokens_cached.reset();
      r.latency_ms = reply.latency_ms;
      r.attempts = reply.attempts;
      if (be_.needs_frames() && r.status == "ok" && work && (a == "physical_motion" || a == "arm_pose")) {
        auto p = Summarise(work->frames, seg.from, seg.to, embodiment_);
        r.grounding = GroundingName(CheckGrounding(a, r.text, p, embodiment_));
      }
      rows.push_back(std::move(r));
    }
    return rows;
  }

  void Count(const backend::AnnotationReply& reply, const std::vector<store::AnnotationRow>& rows) {
    std::lock_guard<std::mutex> lock(tally_.mu);
    JobSummary& sum = tally_.s;
    sum.calls += 1;
    sum.tokens_in += reply.tokens_in;
    sum.tokens_out += reply.tokens_out;
    if (reply.tokens_cached) sum.tokens_cached += *reply.tokens_cached;
    for (const auto& r : rows) {
      if (r.status == "ok") sum.ok++;
      else if (r.status == "failed") sum.failed++;
      else if (r.status == "unavailable") sum.unavailable++;
      else if (r.status == "abstained") sum.abstained++;
      if (!r.grounding.empty()) {
        sum.grounding_checked++;
        if (r.grounding == "consistent") sum.grounding_consistent++;
        if (r.grounding == "contradicted") sum.grounding_contradicted++;
      }
    }
    ProgressCounters& pc = tally_.progress;
    pc.done += static_cast<int64_t>(rows.size());
    pc.failed = sum.failed;
    pc.tokens_in = sum.tokens_in;
    pc.tokens_out = sum.tokens_out;
    if (model_info_)
      pc.dollars = static_cast<double>(sum.tokens_in) * model_info_->price_in_per_m / 1e6 +
                   static_cast<double>(sum.tokens_out) * model_info_->price_out_per_m / 1e6;
    progress_.Update(pc);
  }

  const backend::Backend& be_;
  const PromptSet& prompts_;
  const dataset::Embodiment& embodiment_;
  const ModelInfo* model_info_;
  Tally& tally_;
  Progress& progress_;
  Writer& writer_;
};

// Samples and JPEG-encodes every pending segment's frames of one episode in one decoding pass.
Status EncodeFrames(const dataset::Dataset& ds, int64_t episode_index, const std::string& camera,
                    const JobOptions& o, EpisodeWork& work) {
  DEMIAN_ASSIGN_OR_RETURN(auto src, ds.Video(episode_index, camera));
  std::vector<std::vector<int64_t>> wanted;
  for (const auto& s : work.segments) wanted.push_back(video::UniformIndices(s.from, s.to, o.frames));
  video::SampleOptions so;
  so.width = o.frame_width;
  so.height = o.frame_height;
  std::optional<ScopedCpu> decode_cpu(std::in_place, CpuStage::kDecode);
  DEMIAN_ASSIGN_OR_RETURN(auto images, video::SampleEpisode(src, wanted, so));
  decode_cpu.reset();
  ScopedCpu encode_cpu(CpuStage::kEncode);
  for (const auto& seg_images : images) {
    auto jpegs = std::make_shared<std::vector<std::string>>();
    for (const auto& img : seg_images) {
      DEMIAN_ASSIGN_OR_RETURN(auto j, video::EncodeJpeg(img, 90));
      jpegs->push_back(std::move(j));
    }
    work.jpegs.push_back(std::move(jpegs));
  }
  return Status::Ok();
}

// Reads one episode's columns, metadata and (for a pixel backend) frames into `work`.
Status LoadEpisode(const dataset::Dataset& ds, int64_t episode_index, const EpisodeItems& items,
                   const std::string& camera, const JobOptions& o, const backend::Backend& be,
                   std::vector<std::string> labels, EpisodeWork& work) {
  std::optional<ScopedCpu> dataset_cpu(std::in_place, CpuStage::kDataset);
  auto frames = ds.ReadFrames(episode_index);
  if (!frames.ok()) {
    spdlog::warn("episode {}: {}", episode_index, frames.status().ToString());
    return frames.status();
  }
  work.frames = std::move(frames).value();
  auto meta = ds.Metadata(episode_index);
  if (meta.ok()) work.meta = std::move(meta).value();
  else spdlog::warn("episode {}: metadata: {}", episode_index, meta.status().ToString());
  work.episode_labels = std::move(labels);
  for (const auto& it : items) work.segments.push_back(*it.first);
  dataset_cpu.reset();
  if (be.needs_frames()) {
    Status s = EncodeFrames(ds, episode_index, camera, o, work);
    if (!s.ok()) {
      spdlog::warn("episode {}: frames: {}", episode_index, s.ToString());
      return s;
    }
  }
  return Status::Ok();
}

// Submits one call per aspect (or one per segment in joint mode) for every pending segment.
void SubmitEpisode(const std::shared_ptr<EpisodeWork>& work, const EpisodeItems& items, const dataset::Episode& ep,
                   double fps, const JobOptions& o, const PromptSet& prompts, const dataset::Embodiment& embodiment,
                   backend::Backend& be, Recorder& recorder) {
  for (size_t i = 0; i < work->segments.size(); ++i) {
    const segment::Segment& seg = work->segments[i];
    const std::vector<std::string>& todo = items[i].second;
    std::vector<std::vector<std::string>> calls;
    if (o.joint) calls.push_back(todo);
    else for (const auto& a : todo) calls.push_back({a});
    const std::string shared = SharedContext(seg, ep, fps, work->meta ? &*work->meta : nullptr);
    for (const auto& call_aspects : calls) {
      backend::AnnotationRequest req;
      req.segment = &seg;
      req.aspects = call_aspects;
      req.system_text = prompts.system;
      if (be.needs_frames()) req.frames_jpeg = work->jpegs[i];
      req.context_text = shared;
      for (const auto& a : call_aspects) {
        std::string tail = AspectContext(a, seg, work->episode_labels);
        const std::string& instruction = Lookup(prompts.aspect, a);
        req.instructions[a] = tail.empty() ? instruction : tail + "\n" + instruction;
      }
      req.max_sentences = o.max_sentences;
      req.frames = &work->frames;
      req.metadata = work->meta ? &*work->meta : nullptr;
      req.embodiment = &embodiment;
      req.episode_labels = work->episode_labels;
      work->outstanding++;
      be.Submit(std::move(req), [work, &recorder, &seg, call_aspects](backend::AnnotationReply reply) {
        ScopedCpu cpu(CpuStage::kRecord);
        recorder.Record(seg, call_aspects, reply, work.get());
      });
    }
  }
}

}  // namespace

Result<JobSummary> RunAnnotateJob(const JobOptions& o, backend::Backend& be) {
  const auto t0 = std::chrono::steady_clock::now();
  DEMIAN_RETURN_IF_ERROR(CheckOptions(o));
  // A pixel backend decodes video: load FFmpeg now (ffmpeg_loader.h), so a machine without it
  // fails before any work rather than on the first episode. Loading its ~130 shared objects is
  // CPU only decoding needs, so it is charged to the decode stage (and reported on its own).
  double ffmpeg_load_cpu = 0;
  if (be.needs_frames()) {
    ScopedCpu cpu(CpuStage::kDecode);
    const double before = ThreadCpuSeconds();
    Status loaded = video::FfmpegStatus();
    ffmpeg_load_cpu = ThreadCpuSeconds() - before;
    DEMIAN_RETURN_IF_ERROR(loaded);
  }

  // --- open the dataset, the prompts and the store ---
  std::optional<ScopedCpu> dataset_cpu(std::in_place, CpuStage::kDataset);
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(o.dataset, o.open));
  const auto& info = ds->info();
  DEMIAN_ASSIGN_OR_RETURN(auto embodiment, dataset::ResolveEmbodiment(info, o.embodiment));
  const std::string prompt_set =
      o.prompts.empty() ? (info.format == dataset::Format::kEgoVerse ? "egocentric" : "robot") : o.prompts;
  DEMIAN_ASSIGN_OR_RETURN(auto prompts, LoadPrompts(prompt_set, o.aspects, o.max_sentences, o.prompt_layout));
  DEMIAN_ASSIGN_OR_RETURN(const std::string camera, ChooseCamera(o, info, be));
  dataset_cpu.reset();
  std::optional<ScopedCpu> store_cpu(std::in_place, CpuStage::kStore);
  DEMIAN_ASSIGN_OR_RETURN(auto store, store::Store::Open(o.store));
  // The planner's own connection: segment rows and done keys go through it while the writer
  // thread commits annotations through `store`.
  DEMIAN_ASSIGN_OR_RETURN(auto planner_store, store.Connect());
  store_cpu.reset();
  auto models = LoadModelTable();
  const ModelInfo* model_info = models.ok() ? models->Find(be.model()) : nullptr;

  Tally tally;
  JobSummary& sum = tally.s;
  sum.prompts = prompts.name;
  sum.ffmpeg_load_cpu_seconds = ffmpeg_load_cpu;
  std::vector<std::pair<std::string, std::string>> hashes;
  for (const auto& a : o.aspects) hashes.push_back({a, prompts.aspect_hash[a]});
  const auto& episodes = ds->episodes();
  spdlog::info("{}: {} episodes; segmenting, planning and annotating them in blocks of ~{} segments into {}",
               info.root, episodes.size(), o.block_segments, o.store);

  // --- block by block: segment, record the segments, skip what is done, load, submit ---
  // Replies go to the writer as they come. Nothing here is kept across blocks but the counters,
  // so the job's memory does not grow with the corpus (job.h).
  Progress progress(o.progress);
  Writer writer(&store, std::chrono::milliseconds(o.commit_ms));
  Recorder recorder(be, prompts, embodiment, model_info, tally, progress, writer);
  Slots slots(std::max(1, o.max_episodes_in_flight));
  auto progress_planned = [&](size_t episodes_seen) {
    std::lock_guard<std::mutex> lock(tally.mu);
    tally.progress.total = sum.planned;
    tally.progress.episodes_seen = static_cast<int64_t>(episodes_seen);
    tally.progress.episodes_total = static_cast<int64_t>(episodes.size());
  };
  auto run_blocks = [&]() -> Status {
    size_t next = 0;  // position in episodes of the next episode to segment
    while (next < episodes.size()) {
      Block block;
      {
        std::optional<ScopedCpu> cpu(std::in_place, CpuStage::kDataset);
        for (; next < episodes.size() && static_cast<int64_t>(block.segments.size()) < o.block_segments; ++next) {
          const dataset::Episode& ep = episodes[next];
          DEMIAN_ASSIGN_OR_RETURN(auto segs, segment::SegmentEpisode(*ds, ep, o.strategy, embodiment));
          sum.segments_total += static_cast<int64_t>(segs.size());
          bool any = false;
          for (auto& seg : segs) {
            if (o.limit_segments >= 0 && sum.segments_shard >= o.limit_segments) break;
            if (!InShard(seg.id, o.shard_index, o.shard_count)) continue;
            sum.segments_shard++;
            block.segments.push_back(seg);
            any = true;
          }
          if (!any) continue;
          std::vector<std::string> labels;
          labels.reserve(segs.size());
          for (const auto& seg : segs) labels.push_back(seg.label);
          block.episodes[ep.index] = {next, std::move(labels)};
        }
      }
      if (block.segments.empty()) continue;  // only other shards' segments, or past --limit
      Plan plan;
      {
        ScopedCpu cpu(CpuStage::kStore);
        std::vector<store::SegmentRow> rows;
        rows.reserve(block.segments.size());
        std::vector<std::string> ids;
        ids.reserve(block.segments.size());
        for (const auto& seg : block.segments) {
          rows.push_back({seg, ds->id(), info.root});
          ids.push_back(seg.id);
        }
        DEMIAN_RETURN_IF_ERROR(planner_store.PutSegments(rows));
        rows = {};
        DEMIAN_ASSIGN_OR_RETURN(auto done,
                                planner_store.DoneKeys(be.name(), be.model(), hashes, !o.retry_failed, ids));
        ids = {};
        std::lock_guard<std::mutex> lock(tally.mu);
        plan = MakePlan(block, o.aspects, done, sum);
      }
      progress_planned(next);
      spdlog::debug("block ending at episode {}/{}: {} segments, {} annotations planned so far", next,
                    episodes.size(), block.segments.size(), sum.planned);
      for (auto& [pos, items] : plan) {
        const dataset::Episode& ep = episodes[pos];
        slots.Acquire();
        auto work = std::make_shared<EpisodeWork>();
        work->slots = &slots;  // released when the last reply drops its reference
        Status loaded = LoadEpisode(*ds, ep.index, items, camera, o, be, block.episodes.at(ep.index).second, *work);
        if (!loaded.ok()) {
          recorder.FailAll(items, loaded);
          continue;
        }
        SubmitEpisode(work, items, ep, info.fps, o, prompts, embodiment, be, recorder);
      }
    }
    return Status::Ok();
  };
  Status planned = run_blocks();
  progress_planned(episodes.size());
  // Whatever happened, every submitted call is answered and every reply committed before the
  // objects the callbacks point at go away.
  be.Drain();

  // --- the summary ---
  Status ws = writer.Stop();
  if (sum.planned > 0) progress.Finish(tally.progress);
  spdlog::info("{}: {} segments ({} in this shard), {} annotations planned this run, {} already in {}", info.root,
               sum.segments_total, sum.segments_shard, sum.planned, sum.skipped, o.store);
  sum.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  sum.cpu_seconds = ProcessCpuSeconds();
  sum.cpu_stage_seconds = CpuStageSeconds();
  if (model_info) {
    auto e = EstimateCalls(*model_info, 1, sum.tokens_in, sum.tokens_out);
    sum.flops = e.flops;
    sum.dollars = e.dollars;
  }
  if (!planned.ok()) return planned;
  if (!ws.ok()) return ws;
  return sum;
}

std::string SummaryJson(const JobSummary& s) {
  nlohmann::json j = {
      {"segments_total", s.segments_total}, {"segments_shard", s.segments_shard}, {"planned", s.planned},
      {"skipped", s.skipped}, {"ok", s.ok}, {"failed", s.failed}, {"unavailable", s.unavailable},
      {"abstained", s.abstained}, {"calls", s.calls}, {"tokens_in", s.tokens_in}, {"tokens_out", s.tokens_out},
      {"tokens_cached", s.tokens_cached}, {"flops", s.flops}, {"dollars", s.dollars},
      {"wall_seconds", s.wall_seconds},
      {"calls_per_second", s.wall_seconds > 0 ? static_cast<double>(s.calls) / s.wall_seconds : 0.0},
      {"grounding", {{"checked", s.grounding_checked}, {"consistent", s.grounding_consistent},
                     {"contradicted", s.grounding_contradicted}}},
      {"prompts", s.prompts}};
  // CPU seconds of the process and per stage (common/cpu_stages.h); "other" is the rest
  // (start-up, DuckDB's worker threads, the kinematic backend's arithmetic, waiting threads).
  nlohmann::json cpu = {{"total", s.cpu_seconds}};
  double staged = 0;
  for (int i = 0; i < kCpuStageCount; ++i) {
    cpu[CpuStageName(static_cast<CpuStage>(i))] = s.cpu_stage_seconds[static_cast<size_t>(i)];
    staged += s.cpu_stage_seconds[static_cast<size_t>(i)];
  }
  cpu["other"] = std::max(0.0, s.cpu_seconds - staged);
  j["cpu_seconds"] = std::move(cpu);
  j["ffmpeg_load_cpu_seconds"] = s.ffmpeg_load_cpu_seconds;  // part of cpu_seconds.decode
  return j.dump();
}

}  // namespace demian::annotate
