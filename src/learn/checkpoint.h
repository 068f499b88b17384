// checkpoint.h — what a trained policy carries besides its weights (plain C++): the model
// config, the vocabulary and task texts, the cameras and the openpi observation keys they are
// read from, and the state/action normalisation. Stored as `config.json` in a checkpoint
// directory (layout in learn/train.h); the weights are LibTorch archives beside it.
//
// Thread-safety: values. Errors: Corrupt naming the file and field; NotFound for a directory
// without config.json or `latest`.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"
#include "learn/config.h"
#include "learn/vocab.h"

namespace demian::learn {

struct Normaliser {
  std::vector<float> state_mean, state_std, action_mean, action_std;
};

struct CheckpointMeta {
  ModelConfig model;
  Vocab vocab;
  std::vector<std::string> tasks;          // training task texts (for SplitPrompt)
  std::vector<std::string> cameras;        // dataset feature keys, model camera order
  std::vector<std::string> observation_keys;  // openpi keys, same order
  std::string state_key = "observation/state";
  Normaliser norm;
  nlohmann::json train;                    // the training options and dataset facts

  nlohmann::json ToJson() const;
  static Result<CheckpointMeta> FromJson(const nlohmann::json& j);
};

// Reads DIR/config.json.
Result<CheckpointMeta> ReadCheckpointMeta(const std::string& dir);
// The newest complete step directory of DIR (from DIR/latest), as a path.
Result<std::string> LatestStepDir(const std::string& dir);

// Token ids for the model: task = <bos> + the task's words, padded/truncated to
// 1 + task_tokens; caption = the annotation's words, padded/truncated to caption_tokens.
struct PromptTokens {
  std::vector<int64_t> task, caption;
  int task_words = 0, caption_words = 0;   // before padding (after truncation)
};
PromptTokens TokenizePrompt(const Vocab& vocab, const PromptParts& parts, const ModelConfig& model);

}  // namespace demian::learn
