#include "learn/config.h"

namespace demian::learn {

#define DEMIAN_LEARN_FIELDS(X) \
  X(image_size) X(image_grid) X(cameras) X(state_dim) X(action_dim) X(vocab_size) X(task_tokens) \
  X(caption_tokens) X(width) X(layers) X(heads) X(expert_width) X(horizon) X(euler_steps)
// Added later: absent from older checkpoints, which then keep the struct's defaults.
#define DEMIAN_LEARN_OPTIONAL_FIELDS(X) X(encoder) X(keypoints) X(history) X(history_stride) X(action_history) X(relative_dims) X(head)

nlohmann::json ModelConfig::ToJson() const {
  nlohmann::json j;
#define X(f) j[#f] = f;
  DEMIAN_LEARN_FIELDS(X)
  DEMIAN_LEARN_OPTIONAL_FIELDS(X)
#undef X
  return j;
}

Result<ModelConfig> ModelConfig::FromJson(const nlohmann::json& j) {
  ModelConfig c;
  if (!j.is_object()) return Status::Corrupt("model config: not a JSON object");
#define X(f)                                                                            \
  if (!j.contains(#f) || !j[#f].is_number_integer())                                    \
    return Status::Corrupt("model config: field '" #f "' missing or not an integer"); \
  c.f = j[#f].get<int>();
  DEMIAN_LEARN_FIELDS(X)
#undef X
#define X(f)                                                                          \
  if (j.contains(#f)) {                                                               \
    if (!j[#f].is_number_integer())                                                   \
      return Status::Corrupt("model config: field '" #f "' is not an integer");      \
    c.f = j[#f].get<int>();                                                           \
  }
  DEMIAN_LEARN_OPTIONAL_FIELDS(X)
#undef X
  Status s = c.Validate();
  if (!s.ok()) return Status::Corrupt("model config: " + s.message());
  return c;
}

Status ModelConfig::Validate() const {
  auto bad = [](const char* f, int v) {
    return Status::InvalidArgument(std::string(f) + " out of range (" + std::to_string(v) + ")");
  };
  if (image_size < 8 || image_size > 512) return bad("image_size", image_size);
  if (image_grid < 1 || image_grid > image_size / 4) return bad("image_grid", image_grid);
  if (cameras < 1 || cameras > 8) return bad("cameras", cameras);
  if (state_dim < 1 || state_dim > 4096) return bad("state_dim", state_dim);
  if (action_dim < 1 || action_dim > 4096) return bad("action_dim", action_dim);
  if (vocab_size < 4) return bad("vocab_size", vocab_size);
  if (task_tokens < 1 || task_tokens > 512) return bad("task_tokens", task_tokens);
  if (caption_tokens < 2 || caption_tokens > 1024) return bad("caption_tokens", caption_tokens);
  if (width < 8 || width > 4096) return bad("width", width);
  if (heads < 1 || width % heads != 0) return bad("heads", heads);
  if (layers < 1 || layers > 48) return bad("layers", layers);
  if (expert_width != width) return bad("expert_width", expert_width);
  if (horizon < 1 || horizon > 256) return bad("horizon", horizon);
  if (euler_steps < 1 || euler_steps > 1000) return bad("euler_steps", euler_steps);
  if (encoder != kGrid && encoder != kKeypoints && encoder != kMergedGrid) return bad("encoder", encoder);
  if (encoder == kMergedGrid && 2 * image_grid > image_size / 4) return bad("image_grid", image_grid);
  if (keypoints < 1 || keypoints > 256) return bad("keypoints", keypoints);
  if (head != kFlow && head != kRegression) return bad("head", head);
  if (history != 0 && history != 1) return bad("history", history);
  if (action_history != 0 && action_history != 1) return bad("action_history", action_history);
  if (history_stride < 1 || history_stride > 1000) return bad("history_stride", history_stride);
  if (relative_dims < 0 || relative_dims > action_dim || relative_dims > state_dim) return bad("relative_dims", relative_dims);
  return Status::Ok();
}

}  // namespace demian::learn
