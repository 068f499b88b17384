// cpu_stages.h — where a process's CPU goes, per stage of the annotate pipeline (thread CPU
// time, CLOCK_THREAD_CPUTIME_ID), so a benchmark can report decode, encode, request building,
// HTTP, validation and store separately (bench/client_cpu_bench reads them from the summary).
//
// A ScopedCpu charges the CPU its thread spends inside it to its stage, exclusively: a nested
// scope pauses the enclosing one (the openai I/O thread runs under kHttp and its request
// building, reply validation and reply recording are charged to their own stages). Each scope
// costs two clock_gettime calls (~1 us); scopes are per episode or per call, never per row.
//
// Thread-safety: ScopedCpu and CpuStageSeconds are safe from any thread (relaxed atomic sums;
// the nesting state is thread-local). Ownership: process-wide counters, never reset.
#pragma once

#include <array>

namespace demian {

enum class CpuStage : int {
  kDataset,   // opening the dataset, segmenting, reading episode columns and metadata
  kDecode,    // video decoding and resizing of the sampled frames, and loading FFmpeg for it
  kEncode,    // JPEG encoding of the sampled frames
  kRequest,   // prompts, base64 data URLs and request bodies
  kHttp,      // the HTTP client's I/O thread (libcurl), less the stages nested in it
  kValidate,  // parsing and validating replies
  kRecord,    // turning replies into rows (grounding, costs) and queueing them
  kStore,     // store writes (segments, annotations, the done-keys query)
  kCount,
};

inline constexpr int kCpuStageCount = static_cast<int>(CpuStage::kCount);

// "dataset", "decode", "encode", "request", "http", "validate", "record", "store".
const char* CpuStageName(CpuStage stage);

// CPU seconds of the calling thread / of the whole process (user + sys).
double ThreadCpuSeconds();
double ProcessCpuSeconds();

// CPU seconds charged to each stage so far, indexed by CpuStage.
std::array<double, kCpuStageCount> CpuStageSeconds();

class ScopedCpu {
 public:
  explicit ScopedCpu(CpuStage stage);
  ~ScopedCpu();
  ScopedCpu(const ScopedCpu&) = delete;
  ScopedCpu& operator=(const ScopedCpu&) = delete;

 private:
  int previous_;
};

}  // namespace demian
