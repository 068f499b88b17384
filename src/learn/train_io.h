// train_io.h — the checkpoint files and the learning-rate schedule shared by the two trainers:
// `demian train` (learn/train.h) and `demian train-instructor` (learned_instructor/instructor.h).
//
// INTERNAL to the LibTorch modules src/learn/ and src/learned_instructor/ (includes
// <torch/torch.h>). Layout of a checkpoint directory, as
// learn/train.h describes it: config.json, step-NNNNNNNN/{model.pt, optimizer.pt, state.json},
// `latest`, train_log.jsonl. A step directory is written under a temporary name and renamed, then
// `latest` is replaced atomically; the two newest step directories are kept.
//
// Thread-safety: free functions; one writer per checkpoint directory.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "common/status.h"

namespace demian::learn {

// Writes `content` to path.tmp and renames it over `path`. Errors: Io.
Status WriteFileAtomic(const std::filesystem::path& path, const std::string& content);
// Errors: NotFound (missing), Corrupt (not JSON).
Result<nlohmann::json> ReadJson(const std::filesystem::path& path);
// The fields of config.json a resumed run must agree on: all but train.{steps, threads,
// log_every, checkpoint_every}.
nlohmann::json CheckpointIdentity(const nlohmann::json& meta);
// Creates `out`, refuses (InvalidArgument) one whose config.json differs from `meta` in
// CheckpointIdentity, then writes `meta` as out/config.json. Errors: Io, Corrupt.
Status PrepareCheckpointDir(const std::filesystem::path& out, const nlohmann::json& meta);
// "step-00000042".
std::string StepName(int64_t step);
// Writes out/step-NNNNNNNN (model, optimizer, state.json), points `latest` at it, keeps two.
Status SaveCheckpoint(const std::filesystem::path& out, int64_t step, const std::shared_ptr<torch::nn::Module>& model,
                      torch::optim::Optimizer& optimizer, const nlohmann::json& state);
// Linear warmup to `lr` over `warmup` steps, then cosine decay to 10% of `lr` at `steps`.
double WarmupCosine(double lr, int64_t warmup, int64_t steps, int64_t step);

}  // namespace demian::learn
