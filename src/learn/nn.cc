#include "learn/nn.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "learn/vocab.h"

namespace demian::learn {

namespace F = torch::nn::functional;
using torch::indexing::Slice;

ImageEncoderImpl::ImageEncoderImpl(const ImageEncoderOptions& o) : o_(o) {
  if (o.keypoints > 0) {
    c1_ = register_module("c1", torch::nn::Conv2d(torch::nn::Conv2dOptions(3, 32, 5).stride(2).padding(2)));
    c2_ = register_module("c2", torch::nn::Conv2d(torch::nn::Conv2dOptions(32, 32, 3).stride(1).padding(1)));
    c3_ = register_module("c3", torch::nn::Conv2d(torch::nn::Conv2dOptions(32, o.keypoints, 1)));
    k1_ = register_module("k1", torch::nn::Linear(2, o.width));
    k2_ = register_module("k2", torch::nn::Linear(o.width, o.width));
    // Starts sharp (softmax of 10x the maps): near-uniform maps would put every keypoint at the
    // image centre, whatever the image, and the coordinates would learn slowly.
    log_temperature_ = register_parameter("log_temperature", torch::full({1}, -std::log(10.0)));
    position_ = register_parameter("position", torch::randn({1, o.keypoints, o.width}) * 0.02);
    return;
  }
  c1_ = register_module("c1", torch::nn::Conv2d(torch::nn::Conv2dOptions(3, 32, 5).stride(2).padding(2)));
  c2_ = register_module("c2", torch::nn::Conv2d(torch::nn::Conv2dOptions(32, 64, 3).stride(2).padding(1)));
  c3_ = register_module("c3", torch::nn::Conv2d(torch::nn::Conv2dOptions(64, o.width, 3).stride(2).padding(1)));
  const int pooled = o.merge ? 2 * o.grid : o.grid;
  pool_ = register_module("pool", torch::nn::AdaptiveAvgPool2d(torch::nn::AdaptiveAvgPool2dOptions({pooled, pooled})));
  if (o.merge) merge_ = register_module("merge", torch::nn::Linear(4 * o.width, o.width));
  position_ = register_parameter("position", torch::randn({1, o.grid * o.grid, o.width}) * 0.02);
}

torch::Tensor ImageEncoderImpl::forward(const torch::Tensor& images_u8) {
  auto x = images_u8.permute({0, 3, 1, 2}).to(torch::kFloat32).div(255.0).sub(0.5);
  if (o_.keypoints > 0) {
    x = torch::relu(c1_(x));
    x = torch::relu(c2_(x));
    x = c3_(x);                                           // [N, K, h, w]
    const int64_t n = x.size(0), k = x.size(1), h = x.size(2), w = x.size(3);
    auto p = torch::softmax(x.flatten(2) * torch::exp(-log_temperature_), -1).view({n, k, h, w});
    auto xs = torch::linspace(-1.0, 1.0, w, torch::kFloat32), ys = torch::linspace(-1.0, 1.0, h, torch::kFloat32);
    auto ex = (p.sum(2) * xs).sum(-1), ey = (p.sum(3) * ys).sum(-1);  // [N, K]
    auto xy = torch::stack({ex, ey}, -1);                  // [N, K, 2]
    return k2_(torch::gelu(k1_(xy))) + position_;
  }
  x = torch::relu(c1_(x));
  x = torch::relu(c2_(x));
  x = c3_(x);
  x = pool_(x);                               // [N, W, g, g] (merge: [N, W, 2g, 2g])
  if (o_.merge) {
    const int64_t n = x.size(0), w = x.size(1), g = o_.grid;
    x = x.view({n, w, g, 2, g, 2}).permute({0, 2, 4, 3, 5, 1}).reshape({n, g * g, 4 * w});
    return merge_(x) + position_;
  }
  x = x.flatten(2).transpose(1, 2);           // [N, g*g, W]
  return x + position_;
}

LayerImpl::LayerImpl(int width, int h) : heads(h) {
  ln1 = register_module("ln1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
  ln2 = register_module("ln2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
  qkv = register_module("qkv", torch::nn::Linear(width, 3 * width));
  out = register_module("out", torch::nn::Linear(width, width));
  fc1 = register_module("fc1", torch::nn::Linear(width, 4 * width));
  fc2 = register_module("fc2", torch::nn::Linear(4 * width, width));
}

namespace {

// [B, T, W] -> q, k, v each [B, heads, T, head_dim].
std::array<torch::Tensor, 3> Project(LayerImpl& layer, const torch::Tensor& x) {
  const int64_t b = x.size(0), t = x.size(1), w = x.size(2), h = layer.heads;
  auto qkv = layer.qkv(layer.ln1(x)).view({b, t, 3, h, w / h}).permute({2, 0, 3, 1, 4});
  return {qkv[0], qkv[1], qkv[2]};
}

// Attention of q over (k, v) with an additive key mask [B, 1, 1, K]; returns [B, T, W] and the
// probabilities.
std::pair<torch::Tensor, torch::Tensor> Attend(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                               const torch::Tensor& mask) {
  const double scale = 1.0 / std::sqrt(static_cast<double>(q.size(-1)));
  auto p = torch::softmax(torch::matmul(q, k.transpose(-2, -1)) * scale + mask, -1);
  auto o = torch::matmul(p, v);  // [B, h, T, d]
  o = o.transpose(1, 2).reshape({q.size(0), q.size(2), q.size(1) * q.size(3)});
  return {o, p};
}

torch::Tensor Mlp(LayerImpl& layer, const torch::Tensor& x) {
  return layer.fc2(torch::gelu(layer.fc1(layer.ln2(x))));
}

// Columns of `ids` [B, N] up to the last one that holds a token in any row (at least `min_len`):
// trailing padding is dropped before the transformer, which masks it anyway.
int64_t UsedColumns(const torch::Tensor& ids, int64_t min_len) {
  auto used = ids.ne(Vocab::kPad).any(0).nonzero();
  const int64_t n = used.numel() == 0 ? 0 : used.max().item<int64_t>() + 1;
  return std::min<int64_t>(ids.size(1), std::max(min_len, n));
}

torch::Tensor AdditiveMask(const torch::Tensor& valid) {
  auto m = torch::zeros(valid.sizes(), torch::kFloat32).masked_fill(valid.logical_not(), -1e9);
  return m.unsqueeze(1).unsqueeze(1);
}

// pi0's sinusoidal embedding of the flow time t in [0, 1]: periods from 4e-3 to 4.
torch::Tensor TimeEmbedding(const torch::Tensor& t, int width) {
  const int half = width / 2;
  auto fraction = torch::linspace(0.0, 1.0, half, torch::kFloat32);
  auto period = 4e-3 * torch::pow(4.0 / 4e-3, fraction);
  auto arg = t.to(torch::kFloat32).unsqueeze(1) * (2.0 * M_PI) / period.unsqueeze(0);
  return torch::cat({torch::sin(arg), torch::cos(arg)}, 1);
}

}  // namespace

torch::Tensor LayerForward(LayerImpl& layer, const torch::Tensor& x, const torch::Tensor& mask) {
  auto [q, k, v] = Project(layer, x);
  auto y = x + layer.out(Attend(q, k, v, mask).first);
  return y + Mlp(layer, y);
}

VlaImpl::VlaImpl(const ModelConfig& c) : config_(c) {
  const int w = c.width;
  encoder = register_module("encoder", ImageEncoder(ImageEncoderOptions{
                                           c.image_size, c.image_grid, w, c.encoder == ModelConfig::kKeypoints ? c.keypoints : 0,
                                           c.encoder == ModelConfig::kMergedGrid}));
  token_embedding_ = register_module("token_embedding", torch::nn::Embedding(c.vocab_size, w));
  torch::nn::init::normal_(token_embedding_->weight, 0.0, 0.02);
  camera_embedding_ = register_parameter("camera_embedding", torch::randn({c.cameras, w}) * 0.02);
  text_position_ = register_parameter("text_position", torch::randn({1 + c.task_tokens + c.caption_tokens, w}) * 0.02);
  segment_embedding_ = register_parameter("segment_embedding", torch::randn({4, w}) * 0.02);
  state_in_ = register_module("state_in", torch::nn::Linear(c.state_input(), w));
  prefix_layers_ = register_module("prefix_layers", torch::nn::ModuleList());
  expert_layers_ = register_module("expert_layers", torch::nn::ModuleList());
  for (int l = 0; l < c.layers; ++l) {
    prefix_layers_->push_back(Layer(w, c.heads));
    expert_layers_->push_back(Layer(w, c.heads));
  }
  prefix_norm_ = register_module("prefix_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({w})));
  expert_norm_ = register_module("expert_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({w})));
  action_in_ = register_module("action_in", torch::nn::Linear(c.action_dim, w));
  time_mix1_ = register_module("time_mix1", torch::nn::Linear(2 * w, w));
  time_mix2_ = register_module("time_mix2", torch::nn::Linear(w, w));
  action_out_ = register_module("action_out", torch::nn::Linear(w, c.action_dim));
  action_position_ = register_parameter("action_position", torch::randn({c.horizon, w}) * 0.02);
}

Prefix VlaImpl::EncodePrefix(const Batch& batch) {
  const auto& c = config_;
  const int64_t b = batch.images.size(0), w = c.width, g2 = c.image_tokens();
  auto images = encoder(batch.images.reshape({b * c.cameras, c.image_size, c.image_size, 3}));
  images = images.view({b, c.cameras, g2, w}) + camera_embedding_.view({1, c.cameras, 1, w});
  images = images.reshape({b, c.cameras * g2, w}) + segment_embedding_[0];
  auto state = state_in_(batch.state).unsqueeze(1) + segment_embedding_[1];
  // Trailing padding columns (a task-only batch's whole annotation) are left out: masked keys
  // change nothing, so the outputs are the same and the prefix is shorter. Positions keep their
  // embeddings (the annotation's first word is position 1 + task_tokens either way).
  const int64_t task_len = UsedColumns(batch.task, 1), caption_len = UsedColumns(batch.caption, 1);
  auto task = batch.task.slice(1, 0, task_len), caption = batch.caption.slice(1, 0, caption_len);
  auto text_ids = torch::cat({task, caption}, 1);
  auto positions = torch::cat({text_position_.slice(0, 0, task_len),
                               text_position_.slice(0, 1 + c.task_tokens, 1 + c.task_tokens + caption_len)}, 0);
  auto text = token_embedding_(text_ids) + positions.unsqueeze(0);
  auto segments = torch::cat({segment_embedding_[2].expand({task_len, w}),
                              segment_embedding_[3].expand({caption_len, w})}, 0);
  text = text + segments.unsqueeze(0);
  auto x = torch::cat({images, state, text}, 1);

  Prefix p;
  p.caption_offset = static_cast<int>(c.cameras * g2 + 1 + task_len);
  p.caption_length = static_cast<int>(caption_len);
  p.valid = torch::cat({torch::ones({b, c.cameras * g2 + 1}, torch::kBool), text_ids.ne(Vocab::kPad)}, 1);
  auto mask = AdditiveMask(p.valid);
  for (const auto& m : *prefix_layers_) {
    auto& layer = *m->as<LayerImpl>();
    auto [q, k, v] = Project(layer, x);
    p.keys.push_back(k);
    p.values.push_back(v);
    x = x + layer.out(Attend(q, k, v, mask).first);
    x = x + Mlp(layer, x);
  }
  p.hidden = prefix_norm_(x);
  return p;
}

torch::Tensor VlaImpl::Velocity(const Prefix& prefix, const torch::Tensor& x_t, const torch::Tensor& t,
                                std::vector<torch::Tensor>* attention) {
  const auto& c = config_;
  const int64_t b = x_t.size(0), h = x_t.size(1);
  auto a = action_in_(x_t);
  auto time = TimeEmbedding(t, c.width).unsqueeze(1).expand({b, h, c.width});
  a = time_mix2_(torch::silu(time_mix1_(torch::cat({a, time}, 2)))) + action_position_.slice(0, 0, h).unsqueeze(0);
  auto mask = AdditiveMask(torch::cat({prefix.valid, torch::ones({b, h}, torch::kBool)}, 1));
  size_t l = 0;
  for (const auto& m : *expert_layers_) {
    auto& layer = *m->as<LayerImpl>();
    auto [q, k, v] = Project(layer, a);
    auto keys = torch::cat({prefix.keys[l], k}, 2), values = torch::cat({prefix.values[l], v}, 2);
    auto [o, probs] = Attend(q, keys, values, mask);
    if (attention) attention->push_back(probs);
    a = a + layer.out(o);
    a = a + Mlp(layer, a);
    ++l;
  }
  return action_out_(expert_norm_(a));
}

torch::Tensor VlaImpl::Sample(const Prefix& prefix, const torch::Tensor& noise, std::vector<torch::Tensor>* attention) {
  if (config_.head == ModelConfig::kRegression)
    return Velocity(prefix, torch::zeros_like(noise), torch::zeros({noise.size(0)}, torch::kFloat32), attention);
  const int steps = config_.euler_steps;
  const double dt = -1.0 / steps;
  auto x = noise;
  for (int k = 0; k < steps; ++k) {
    auto t = torch::full({noise.size(0)}, 1.0 + k * dt, torch::kFloat32);
    x = x + dt * Velocity(prefix, x, t, attention);
  }
  return x;
}

torch::Tensor CaptionLmLoss(const torch::Tensor& hidden, const torch::Tensor& W, const torch::Tensor& caption) {
  const int64_t n = caption.size(1);
  if (n < 2) return (hidden.sum() * 0.0);
  auto h = hidden.slice(1, 0, n - 1);                       // h_1 .. h_{N-1}
  auto targets = caption.slice(1, 1, n);                    // c_2 .. c_N
  auto m = caption.slice(1, 0, n - 1).ne(Vocab::kPad).logical_and(targets.ne(Vocab::kPad)).to(torch::kFloat32);
  auto logp = torch::log_softmax(torch::matmul(h, W.t()), -1).gather(-1, targets.unsqueeze(-1)).squeeze(-1);
  auto count = m.sum();
  return -(logp * m).sum() / torch::clamp_min(count, 1.0);
}

Losses ComputeLosses(Vla& model, const Batch& batch, double lambda_lm) {
  Prefix prefix = model->EncodePrefix(batch);
  const int64_t b = batch.actions.size(0);
  Losses out;
  if (model->config().head == ModelConfig::kRegression) {
    auto chunk = model->Velocity(prefix, torch::zeros_like(batch.actions), torch::zeros({b}, torch::kFloat32));
    out.flow = F::l1_loss(chunk, batch.actions);
  } else {
    auto noise = torch::randn_like(batch.actions);
    auto x = torch::_standard_gamma(torch::full({b}, 1.5, torch::kFloat32));
    auto y = torch::_standard_gamma(torch::full({b}, 1.0, torch::kFloat32));
    auto t = 0.999 * x / (x + y) + 0.001;
    auto t3 = t.view({b, 1, 1});
    auto x_t = t3 * noise + (1.0 - t3) * batch.actions;
    auto target = noise - batch.actions;
    out.flow = F::mse_loss(model->Velocity(prefix, x_t, t), target);
  }
  const int64_t n = prefix.caption_length;
  auto hidden = prefix.hidden.slice(1, prefix.caption_offset, prefix.caption_offset + n);
  auto caption = batch.caption.slice(1, 0, n);
  if (lambda_lm > 0) {
    out.caption = CaptionLmLoss(hidden, model->embedding_weight(), caption);
    out.total = out.flow + lambda_lm * out.caption;
  } else {
    // Reported, not trained on.
    out.caption = CaptionLmLoss(hidden.detach(), model->embedding_weight().detach(), caption);
    out.total = out.flow;
  }
  return out;
}

BatchBuilder::BatchBuilder(const Demos& demos, const CheckpointMeta& meta, int shift)
    : demos_(demos), meta_(meta), shift_(shift) {
  for (const auto& parts : demos.prompt_parts) tokens_.push_back(TokenizePrompt(meta.vocab, parts, meta.model));
}

void TargetRow(const Demos& d, int relative_dims, int64_t f, int64_t j, float* out) {
  const int64_t ep = d.episode_of[static_cast<size_t>(f)];
  const int64_t last = d.episode_start[static_cast<size_t>(ep)] + d.episode_length[static_cast<size_t>(ep)] - 1;
  const int64_t g = std::min(f + j, last);
  for (int k = 0; k < d.action_dim; ++k) {
    float a = d.action[static_cast<size_t>(g * d.action_dim + k)];
    if (k < relative_dims) a -= d.state[static_cast<size_t>(f * d.state_dim + k)];
    out[k] = a;
  }
}

int64_t HistoryFrame(const Demos& d, int64_t f, int stride) {
  const int64_t first = d.episode_start[static_cast<size_t>(d.episode_of[static_cast<size_t>(f)])];
  return std::max(first, f - stride);
}

void PreviousChunk(const Demos& d, const CheckpointMeta& meta, int64_t f, float* out) {
  const auto& c = meta.model;
  const int64_t n = static_cast<int64_t>(c.horizon) * c.action_dim;
  std::fill(out, out + n + 1, 0.f);
  const int64_t first = d.episode_start[static_cast<size_t>(d.episode_of[static_cast<size_t>(f)])];
  if (f - c.history_stride < first) return;
  // Row j of the previous chunk is the target row j - stride of frame f's own chunk.
  for (int64_t j = 0; j < c.horizon; ++j) {
    float* row = out + j * c.action_dim;
    TargetRow(d, c.relative_dims, f, j - c.history_stride, row);
    for (int k = 0; k < c.action_dim; ++k)
      row[k] = (row[k] - meta.norm.action_mean[static_cast<size_t>(k)]) / meta.norm.action_std[static_cast<size_t>(k)];
  }
  out[n] = 1.f;
}

Batch BatchBuilder::Sample(uint64_t seed, int64_t step, int batch) const {
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(step) * 0xBF58476D1CE4E5B9ull + 1);
  std::vector<int64_t> frames(static_cast<size_t>(batch));
  const uint64_t n = static_cast<uint64_t>(demos_.frames);
  for (auto& f : frames) f = static_cast<int64_t>(((rng() >> 32) * n) >> 32);
  if (shift_ <= 0) return Frames(frames);
  // Drawn after the frames, so a run without augmentation samples the same frames.
  std::vector<int> offsets(frames.size() * static_cast<size_t>(meta_.model.cameras) * 2);
  const uint64_t span = static_cast<uint64_t>(2 * shift_ + 1);
  for (auto& v : offsets) v = static_cast<int>(((rng() >> 32) * span) >> 32) - shift_;
  return Frames(frames, &offsets);
}

Batch BatchBuilder::Frames(const std::vector<int64_t>& frames, const std::vector<int>* offsets) const {
  const auto& c = meta_.model;
  const int64_t b = static_cast<int64_t>(frames.size()), s = c.image_size, cams = c.cameras;
  const int64_t sd = c.state_dim, ad = c.action_dim, h = c.horizon;
  const size_t per_image = static_cast<size_t>(s * s * 3);
  Batch out;
  const int64_t sw = c.state_input();
  out.images = torch::empty({b, cams, s, s, 3}, torch::kUInt8);
  out.state = torch::empty({b, sw}, torch::kFloat32);
  out.task = torch::empty({b, 1 + c.task_tokens}, torch::kInt64);
  out.caption = torch::empty({b, c.caption_tokens}, torch::kInt64);
  out.actions = torch::empty({b, h, ad}, torch::kFloat32);
  uint8_t* img = out.images.data_ptr<uint8_t>();
  float* st = out.state.data_ptr<float>();
  float* act = out.actions.data_ptr<float>();
  int64_t* task = out.task.data_ptr<int64_t>();
  int64_t* cap = out.caption.data_ptr<int64_t>();
  const auto& norm = meta_.norm;
  std::vector<float> row(static_cast<size_t>(ad));
  for (int64_t i = 0; i < b; ++i) {
    const int64_t f = frames[static_cast<size_t>(i)];
    if (offsets == nullptr) {
      std::memcpy(img + i * cams * per_image, demos_.Pixels(f, 0), cams * per_image);
    } else {
      for (int64_t cam = 0; cam < cams; ++cam) {
        const int dx = (*offsets)[static_cast<size_t>((i * cams + cam) * 2)];
        const int dy = (*offsets)[static_cast<size_t>((i * cams + cam) * 2 + 1)];
        const uint8_t* src = demos_.Pixels(f, static_cast<int>(cam));
        uint8_t* dst = img + (i * cams + cam) * per_image;
        for (int64_t y = 0; y < s; ++y) {
          const int64_t sy = std::clamp<int64_t>(y + dy, 0, s - 1);
          for (int64_t x = 0; x < s; ++x) {
            const int64_t sx = std::clamp<int64_t>(x + dx, 0, s - 1);
            std::memcpy(dst + (y * s + x) * 3, src + (sy * s + sx) * 3, 3);
          }
        }
      }
    }
    for (int64_t k = 0; k < sd; ++k)
      st[i * sw + k] = (demos_.state[static_cast<size_t>(f * sd + k)] - norm.state_mean[k]) / norm.state_std[k];
    if (c.history) {
      const int64_t p = HistoryFrame(demos_, f, c.history_stride);
      for (int64_t k = 0; k < sd; ++k)
        st[i * sw + sd + k] = (demos_.state[static_cast<size_t>(p * sd + k)] - norm.state_mean[k]) / norm.state_std[k];
    }
    if (c.action_history) PreviousChunk(demos_, meta_, f, st + i * sw + sd * (1 + c.history));
    for (int64_t j = 0; j < h; ++j) {
      TargetRow(demos_, c.relative_dims, f, j, row.data());
      for (int64_t k = 0; k < ad; ++k)
        act[(i * h + j) * ad + k] = (row[static_cast<size_t>(k)] - norm.action_mean[k]) / norm.action_std[k];
    }
    const auto& t = tokens_[static_cast<size_t>(demos_.prompt[static_cast<size_t>(f)])];
    std::copy(t.task.begin(), t.task.end(), task + i * (1 + c.task_tokens));
    std::copy(t.caption.begin(), t.caption.end(), cap + i * c.caption_tokens);
  }
  return out;
}

Batch ObservationBatch(const CheckpointMeta& meta, const std::vector<Image>& images, const std::vector<float>& state,
                       const std::vector<float>& previous_state, const std::vector<float>& previous_actions,
                       const std::string& prompt, PromptTokens* tokens) {
  const auto& c = meta.model;
  const int64_t s = c.image_size, cams = c.cameras, sd = c.state_dim;
  const std::vector<float>& prev = previous_state.size() == static_cast<size_t>(sd) ? previous_state : state;
  Batch out;
  out.images = torch::empty({1, cams, s, s, 3}, torch::kUInt8);
  for (int64_t k = 0; k < cams; ++k)
    std::memcpy(out.images.data_ptr<uint8_t>() + k * s * s * 3, images[static_cast<size_t>(k)].rgb.data(),
                static_cast<size_t>(s * s * 3));
  out.state = torch::zeros({1, c.state_input()}, torch::kFloat32);
  float* st = out.state.data_ptr<float>();
  for (int64_t k = 0; k < sd; ++k) {
    st[k] = (state[static_cast<size_t>(k)] - meta.norm.state_mean[k]) / meta.norm.state_std[k];
    if (c.history) st[sd + k] = (prev[static_cast<size_t>(k)] - meta.norm.state_mean[k]) / meta.norm.state_std[k];
  }
  const size_t chunk = static_cast<size_t>(c.horizon) * c.action_dim;
  if (c.action_history && previous_actions.size() == chunk) {
    float* pa = st + sd * (1 + c.history);
    for (size_t i = 0; i < chunk; ++i) {
      const size_t k = i % static_cast<size_t>(c.action_dim);
      float a = previous_actions[i];
      if (static_cast<int>(k) < c.relative_dims) a -= state[k];
      pa[i] = (a - meta.norm.action_mean[k]) / meta.norm.action_std[k];
    }
    pa[chunk] = 1.f;
  }
  PromptTokens t = TokenizePrompt(meta.vocab, SplitPrompt(prompt, meta.tasks), c);
  out.task = torch::tensor(t.task, torch::kInt64).unsqueeze(0);
  out.caption = torch::tensor(t.caption, torch::kInt64).unsqueeze(0);
  if (tokens) *tokens = std::move(t);
  return out;
}

}  // namespace demian::learn
