// backend.h — what produces the text of an annotation.
//
// The job runner (annotate/) builds one AnnotationRequest per (segment, aspect) — or one per
// segment in joint mode — and submits it; the backend calls `done` exactly once with the
// outcome. Two backends exist: `kinematic` (embedded, answers from proprioception and metadata,
// synchronously inside Submit) and `openai` (OpenAI-compatible chat completions over libcurl's
// multi interface, answers from its own I/O thread).
//
// Ownership: the backend copies what it needs from the request; frames are shared, read-only.
// Thread-safety: Submit may be called from one thread at a time; `done` may run on a backend
// thread and must be thread-safe on the caller's side. Drain() blocks until every submitted
// request has completed.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/aspects.h"
#include "common/status.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"
#include "segment/segment.h"

namespace demian::backend {

// The four DeMiAn aspects, in canonical order (common/aspects.h).
using ::demian::AllAspects;

enum class AnnotationStatus { kOk, kFailed, kAbstained, kUnavailable };
const char* StatusName(AnnotationStatus s);  // "ok" | "failed" | "abstained" | "unavailable"

struct AnnotationRequest {
  const segment::Segment* segment = nullptr;  // valid until `done` returns
  std::vector<std::string> aspects;           // one aspect (per-aspect mode) or all (joint mode)
  // Prompt parts, shared part first so prefix-caching servers reuse it across aspects:
  std::string system_text;
  std::shared_ptr<const std::vector<std::string>> frames_jpeg;  // encoded JPEG bytes, in order
  std::string context_text;                                      // task, scene, neighbours, ...
  std::map<std::string, std::string> instructions;               // aspect -> aspect instruction
  int max_sentences = 2;
  // For backends that read the numbers instead of the pixels (kinematic):
  const dataset::FrameData* frames = nullptr;          // the episode's columns; valid until done
  const dataset::EpisodeMeta* metadata = nullptr;      // may be null
  const dataset::Embodiment* embodiment = nullptr;
  std::vector<std::string> episode_labels;             // labels of every segment of the episode
};

struct AspectResult {
  AnnotationStatus status = AnnotationStatus::kFailed;
  std::string text;   // "" unless ok
  std::string error;  // why, when failed/unavailable
};

struct AnnotationReply {
  std::map<std::string, AspectResult> results;  // one entry per requested aspect
  int64_t tokens_in = 0;
  int64_t tokens_out = 0;
  std::optional<int64_t> tokens_cached;  // nullopt = the server did not say
  double latency_ms = 0;
  int attempts = 1;
  std::string model;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;   // "kinematic" | "openai"
  virtual std::string model() const = 0;  // model name recorded with each annotation
  // Whether requests need sampled, JPEG-encoded frames (the job runner skips decoding if not).
  virtual bool needs_frames() const = 0;
  virtual void Submit(AnnotationRequest request, std::function<void(AnnotationReply)> done) = 0;
  virtual void Drain() = 0;
};

}  // namespace demian::backend
