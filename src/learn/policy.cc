#include "learn/policy.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>

#include <ATen/CPUGeneratorImpl.h>

#include "learn/demos.h"
#include "learn/nn.h"

namespace demian::learn {

namespace fs = std::filesystem;

struct Policy::Impl {
  CheckpointMeta meta;
  PolicyOptions options;
  std::string step_dir;
  int64_t step = 0;
  Vla model{nullptr};
  std::mutex mu;
};

Policy::Policy(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Policy::~Policy() = default;
const CheckpointMeta& Policy::meta() const { return impl_->meta; }
int64_t Policy::step() const { return impl_->step; }
const std::string& Policy::step_dir() const { return impl_->step_dir; }

Result<std::unique_ptr<Policy>> Policy::Load(const std::string& dir, const PolicyOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  DEMIAN_ASSIGN_OR_RETURN(impl->meta, ReadCheckpointMeta(dir));
  DEMIAN_ASSIGN_OR_RETURN(impl->step_dir, LatestStepDir(dir));
  {
    std::ifstream in(fs::path(impl->step_dir) / "state.json", std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    auto j = nlohmann::json::parse(ss.str(), nullptr, false);
    if (j.is_object()) impl->step = j.value("step", int64_t{0});
  }
  ConfigureThreads(options.threads);
  try {
    impl->model = Vla(impl->meta.model);
    torch::load(impl->model, (fs::path(impl->step_dir) / "model.pt").string());
    impl->model->eval();
  } catch (const std::exception& e) {
    return Status::Corrupt(impl->step_dir + "/model.pt: the weights do not load into the model of config.json: " +
                           std::string(e.what()).substr(0, 300));
  }
  return std::unique_ptr<Policy>(new Policy(std::move(impl)));
}

Result<PolicyOutput> Policy::Infer(const Observation& obs, bool want_attention) {
  const auto& meta = impl_->meta;
  const auto& c = meta.model;
  if (static_cast<int>(obs.images.size()) != c.cameras)
    return Status::InvalidArgument("expected " + std::to_string(c.cameras) + " camera images, got " +
                                   std::to_string(obs.images.size()));
  for (size_t k = 0; k < obs.images.size(); ++k) {
    const auto& im = obs.images[k];
    if (im.width <= 0 || im.height <= 0 || im.rgb.size() != static_cast<size_t>(im.width) * im.height * 3)
      return Status::InvalidArgument("image '" + meta.observation_keys[k] + "' is empty or not RGB");
  }
  if (static_cast<int>(obs.state.size()) != c.state_dim)
    return Status::InvalidArgument("'" + meta.state_key + "' has " + std::to_string(obs.state.size()) +
                                   " values, the policy was trained on " + std::to_string(c.state_dim));
  if (!obs.previous_state.empty() && obs.previous_state.size() != obs.state.size())
    return Status::InvalidArgument("the previous state has " + std::to_string(obs.previous_state.size()) +
                                   " values, the state " + std::to_string(obs.state.size()));
  if (!obs.previous_actions.empty() && obs.previous_actions.size() != static_cast<size_t>(c.horizon * c.action_dim))
    return Status::InvalidArgument("the previous actions have " + std::to_string(obs.previous_actions.size()) +
                                   " values, a chunk " + std::to_string(c.horizon * c.action_dim));
  std::vector<Image> small;
  for (const auto& im : obs.images)
    small.push_back(im.width == c.image_size && im.height == c.image_size ? im : DownscaleImage(im, c.image_size));
  std::lock_guard lock(impl_->mu);
  const auto t0 = std::chrono::steady_clock::now();
  PolicyOutput out;
  out.horizon = c.horizon;
  out.action_dim = c.action_dim;
  try {
    torch::NoGradGuard no_grad;
    PromptTokens tokens;
    Batch batch = ObservationBatch(meta, small, obs.state, obs.previous_state, obs.previous_actions, obs.prompt, &tokens);
    Prefix prefix = impl_->model->EncodePrefix(batch);
    auto gen = at::detail::createCPUGenerator(impl_->options.seed);
    auto noise = torch::randn({1, c.horizon, c.action_dim}, gen, torch::kFloat32);
    std::vector<torch::Tensor> attention;
    auto chunk = impl_->model->Sample(prefix, noise, want_attention ? &attention : nullptr).contiguous();
    const float* a = chunk.data_ptr<float>();
    out.actions.resize(static_cast<size_t>(c.horizon * c.action_dim));
    for (int j = 0; j < c.horizon; ++j)
      for (int k = 0; k < c.action_dim; ++k)
        out.actions[static_cast<size_t>(j * c.action_dim + k)] =
            a[j * c.action_dim + k] * meta.norm.action_std[static_cast<size_t>(k)] + meta.norm.action_mean[static_cast<size_t>(k)] +
            (k < c.relative_dims ? obs.state[static_cast<size_t>(k)] : 0.f);
    if (want_attention && !attention.empty()) {
      const int64_t p = prefix.valid.size(1);
      // [steps * layers] x [1, heads, H, P + H] -> mean over steps and action queries, prefix keys.
      const int passes = c.head == ModelConfig::kRegression ? 1 : c.euler_steps;
      auto stacked = torch::stack(attention, 0).view({passes, c.layers, c.heads, c.horizon, -1});
      auto per_head = stacked.slice(4, 0, p).mean(3).mean(0);  // [layers, heads, P]
      // Normalised over the prefix keys: the share the action tokens give each other is dropped.
      per_head = (per_head / per_head.sum(-1, true).clamp_min(1e-12)).contiguous();
      auto valid = prefix.valid[0].contiguous();
      const bool* v = valid.data_ptr<bool>();
      const float* ph = per_head.data_ptr<float>();
      auto& m = out.attention;
      m.layers = c.layers;
      m.heads = c.heads;
      std::vector<int64_t> keep;
      const int g2 = c.image_tokens();
      for (int64_t i = 0; i < p; ++i) {
        if (!v[i]) continue;
        keep.push_back(i);
        if (i < c.cameras * g2) {
          std::string cam = meta.cameras[static_cast<size_t>(i / g2)];
          auto dot = cam.rfind('.');
          m.tokens.push_back((dot == std::string::npos ? cam : cam.substr(dot + 1)) + "#" + std::to_string(i % g2));
          m.kinds.push_back("image");
        } else if (i == c.cameras * g2) {
          m.tokens.push_back("state");
          m.kinds.push_back("state");
        } else if (i < prefix.caption_offset) {
          m.tokens.push_back(meta.vocab.Word(static_cast<int>(tokens.task[static_cast<size_t>(i - c.cameras * g2 - 1)])));
          m.kinds.push_back("task");
        } else {
          m.tokens.push_back(meta.vocab.Word(static_cast<int>(tokens.caption[static_cast<size_t>(i - prefix.caption_offset)])));
          m.kinds.push_back("annotation");
        }
      }
      m.per_head.resize(static_cast<size_t>(c.layers * c.heads) * keep.size());
      m.mean.assign(keep.size(), 0.f);
      for (int l = 0; l < c.layers; ++l)
        for (int h = 0; h < c.heads; ++h)
          for (size_t k = 0; k < keep.size(); ++k) {
            float w = ph[(static_cast<int64_t>(l) * c.heads + h) * p + keep[k]];
            m.per_head[(static_cast<size_t>(l) * c.heads + h) * keep.size() + k] = w;
            m.mean[k] += w / static_cast<float>(c.layers * c.heads);
          }
      out.has_attention = true;
    }
  } catch (const std::exception& e) {
    return Status::Internal(std::string("LibTorch: ") + e.what());
  }
  out.infer_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace demian::learn
