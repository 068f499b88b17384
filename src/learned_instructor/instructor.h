// instructor.h — the learned instructor (issue 15): a small image + task -> annotation model
// trained on `demian sft`'s data with LibTorch (plain C++ interface; LibTorch stays in
// learned_instructor/instructor.cc). `demian train-instructor` trains it, `demian
// instructor-server` serves it over OpenAI chat-completions (learned_instructor/instructor_server.h),
// `demian serve --instructor learned` and `demian instruct --backend learned` reach it like any
// served fine-tuned VLM. The VLA's modules it is built from (image encoder, decoder layers,
// vocabulary, checkpoint files) are src/learn/'s.
//
// Model: the initial frames (up to `frames`, a missing one repeats the last; none = black) each go
// through an ImageEncoder (learn/nn.h, the policy's design) to image_grid^2 tokens plus a
// per-frame embedding; then <bos> + the task's words (learn/vocab.h Words, lower-cased); then the
// annotation as caption pieces after a <bos>. One stack of pre-norm layers (LayerForward) with a
// prefix-LM mask: image and task tokens attend to each other, caption tokens to the prefix and to
// the caption tokens before them. A tied LM head predicts the next caption piece; the sequence
// ends with <eos>, so an empty annotation (abstain) is <eos> right after <bos>.
//
// Caption pieces (CaptionPieces) keep case and punctuation, so an answer can match its target
// exactly: maximal runs of ASCII letters/digits, or one other character (a whole UTF-8
// sequence); a piece that followed whitespace carries a leading space (the first piece always
// does). JoinPieces concatenates and trims. Pieces not seen in training map to <unk>.
//
// Training data (read from the SFT directory):
//   recipe sampled | top1: messages.jsonl (user = image_url parts with paths relative to the
//     directory + a text part; assistant = the target, "" = abstain). The two recipes differ in
//     how `demian sft` drew the targets (--recipe softmax | top1); the loss is the same:
//     token-mean cross-entropy of the caption pieces and <eos>.
//   recipe dpo: dpo_trl.jsonl (images, prompt, chosen, rejected). The model starts from the SFT
//     checkpoint `reference` and is trained with the DPO loss
//     -log sigmoid(beta ((log pi(c) - log ref(c)) - (log pi(r) - log ref(r)))) against a frozen
//     copy of it (sequence log-probabilities summed over pieces and <eos>).
//   examples.jsonl (when present, written by `demian sft`) gives each example's episode; with
//   holdout_every N > 0, per task, every N-th of its distinct episodes (in file order) is held out
//   of training and listed in config.json for EvaluateInstructor.
// Batches: `batch` examples drawn uniformly with a generator seeded by (seed, step), so a
// resumed run sees the same batches. AdamW, warmup + cosine (learn/train_io.h), gradient norm
// clipped at 1. Checkpoints exactly as `demian train` writes them (learn/train.h: config.json,
// step-N/, latest, train_log.jsonl; rerun to resume); config.json has format
// "demian-instructor/1".
//
// Decoding: greedy (temperature 0) or sampled (softmax(logits / T), a generator seeded per call);
// <pad>, <unk> and <bos> are never produced. It stops at <eos>, at caption_tokens pieces, or
// before a piece that would make a third sentence (backend::CountSentences) or pass 600
// characters, so every answer passes serve::ValidateAnnotation.
//
// Threads: torch's intra-op pool is set to `threads` (0 = all cores); 1 thread is bit-for-bit
// deterministic. Thread-safety: LearnedInstructor::Answer may be called from several threads (a
// mutex serialises them); TrainInstructor: one per `out` at a time.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace demian::learned_instructor {

struct InstructorConfig {
  int image_size = 32;  // frames are shrunk to this many pixels a side (DownscaleImage)
  int image_grid = 2;   // tokens per frame = grid^2
  int frames = 3;
  int task_tokens = 16;     // task words kept after <bos>
  int caption_tokens = 96;  // caption pieces kept (then <eos>); the kinematic captions have <= 60
  int width = 64;
  int layers = 2;
  int heads = 4;
  int vocab_size = 0;  // set from the data

  nlohmann::json ToJson() const;
  // Errors: Corrupt naming the field.
  static Result<InstructorConfig> FromJson(const nlohmann::json& j);
  // InvalidArgument naming the first field out of range.
  Status Validate() const;
};

std::vector<std::string> CaptionPieces(const std::string& text);
std::string JoinPieces(const std::vector<std::string>& pieces);

// A JPEG or PNG file (by its signature). Errors: NotFound, Corrupt.
Result<Image> ReadImageFile(const std::string& path);

// One SFT example or DPO pair as read from the SFT directory.
struct InstructorExample {
  std::vector<std::string> images;  // absolute paths
  std::string task;
  std::string target;    // SFT target, or DPO chosen
  std::string rejected;  // DPO only
  int64_t episode = -1;  // from examples.jsonl; -1 when unknown
};

// Reads DIR/messages.jsonl (dpo = false) or DIR/dpo_trl.jsonl (dpo = true), with the episodes of
// DIR/examples.jsonl when it has one line per example. Errors: NotFound, Corrupt naming the line.
Result<std::vector<InstructorExample>> ReadInstructorExamples(const std::string& dir, bool dpo);

struct InstructorProgress {
  int64_t step = 0, steps = 0;
  double loss = 0, lr = 0, steps_per_s = 0;
};

struct InstructorTrainOptions {
  std::string sft;                 // `demian sft --out` directory
  std::string out;                 // checkpoint directory
  std::string recipe = "sampled";  // sampled | top1 | dpo
  std::string reference;           // dpo: the SFT checkpoint directory (its latest step)
  double dpo_beta = 0.1;
  int64_t steps = 400;
  int batch = 16;
  double lr = 1e-3;
  double weight_decay = 1e-2;
  int64_t warmup = 20;
  uint64_t seed = 0;
  int threads = 0;
  int64_t checkpoint_every = 100;
  int64_t log_every = 20;
  int64_t stop_at = 0;     // > 0: stop (checkpointed) once this many steps are done
  int holdout_every = 0;   // 0 = train on every episode
  InstructorConfig model;  // vocab_size from the data; ignored for dpo (the reference's)
  std::function<void(const InstructorProgress&)> on_progress;
};

struct InstructorTrainSummary {
  int64_t steps = 0, resumed_from = 0;
  int64_t examples = 0, held_out = 0, vocab = 0, parameters = 0;
  double first_loss = 0, last_loss = 0;
  double seconds = 0;
  std::string checkpoint;  // the step directory written last
};

// Errors: those of ReadInstructorExamples and of decoding the frames; InvalidArgument for options
// out of range, an `out` trained with other data or configuration, or no training example;
// Io when a checkpoint cannot be written; Internal for a LibTorch failure.
Result<InstructorTrainSummary> TrainInstructor(const InstructorTrainOptions& options);

struct InstructorOptions {
  int threads = 0;
  double temperature = 0;  // default decoding temperature; 0 = greedy
  uint64_t seed = 0;
};

struct Generation {
  std::string text;           // "" = abstain
  int prompt_tokens = 0;      // image + task tokens
  int completion_tokens = 0;  // pieces + <eos> (when produced)
  double ms = 0;
};

class LearnedInstructor {
 public:
  // Reads DIR/config.json and the weights of DIR/latest. Errors: NotFound, Corrupt.
  static Result<std::unique_ptr<LearnedInstructor>> Load(const std::string& dir, const InstructorOptions& options = {});
  ~LearnedInstructor();
  LearnedInstructor(const LearnedInstructor&) = delete;
  LearnedInstructor& operator=(const LearnedInstructor&) = delete;

  // `images`: up to config().frames RGB frames, any size. temperature < 0 = the options' default;
  // `seed` seeds sampled decoding. Errors: InvalidArgument (inconsistent image), Internal.
  Result<Generation> Answer(const std::string& task, const std::vector<Image>& images, double temperature = -1,
                            uint64_t seed = 0);
  const InstructorConfig& config() const;
  int64_t step() const;
  const nlohmann::json& train_info() const;  // config.json's "train" (held-out episodes, recipe, ...)

  struct Impl;

 private:
  explicit LearnedInstructor(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Longest-common-subsequence F1 over caption words (learn/vocab.h Words); 1 for two empty texts.
double RougeL(const std::string& candidate, const std::string& reference);
// The deterministic paraphrase EvaluateInstructor uses for "unseen task texts": a polite prefix
// and verb/noun synonyms ("pick up" -> "grab", "place" -> "put", ...).
std::string ParaphraseTask(const std::string& task);

struct InstructorEvalOptions {
  std::string checkpoint;
  std::string sft;            // a softmax/top1 SFT directory with examples.jsonl
  bool all_examples = false;  // evaluate every example, not only the checkpoint's held-out episodes
  int threads = 1;
};

// Offline figures on the held-out episodes' examples (docs/instructor.md): aspect-choice agreement
// with the reward table's per-task argmax (the answer's aspect = the caption of the segment it
// is closest to by ROUGE-L), abstain precision/recall, exact match and ROUGE-L against the
// targets, per-answer latency p50/p99; the same on paraphrased task texts under "paraphrased".
// Errors: those of Load and ReadInstructorExamples; InvalidArgument when examples.jsonl is missing
// or nothing is held out.
Result<nlohmann::json> EvaluateInstructor(const InstructorEvalOptions& options);

}  // namespace demian::learned_instructor
