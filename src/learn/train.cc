#include "learn/train.h"

#include <dlfcn.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include <spdlog/spdlog.h>

#include "learn/checkpoint.h"
#include "learn/demos.h"
#include "learn/nn.h"
#include "learn/runtime.h"
#include "learn/train_io.h"

namespace demian::learn {

namespace fs = std::filesystem;

namespace {

Normaliser ComputeNormaliser(const Demos& d, const ModelConfig& model) {
  Normaliser n;
  auto stats = [&](const std::vector<float>& v, int dim, std::vector<float>& mean, std::vector<float>& sd) {
    mean.assign(static_cast<size_t>(dim), 0.f);
    sd.assign(static_cast<size_t>(dim), 1.f);
    std::vector<double> s(static_cast<size_t>(dim), 0), s2(static_cast<size_t>(dim), 0);
    const int64_t frames = static_cast<int64_t>(v.size()) / dim;
    for (int64_t f = 0; f < frames; ++f)
      for (int i = 0; i < dim; ++i) {
        double x = v[static_cast<size_t>(f * dim + i)];
        s[static_cast<size_t>(i)] += x;
        s2[static_cast<size_t>(i)] += x * x;
      }
    for (int i = 0; i < dim; ++i) {
      double m = s[static_cast<size_t>(i)] / std::max<int64_t>(1, frames);
      double var = s2[static_cast<size_t>(i)] / std::max<int64_t>(1, frames) - m * m;
      mean[static_cast<size_t>(i)] = static_cast<float>(m);
      // A constant dimension keeps unit scale instead of exploding.
      sd[static_cast<size_t>(i)] = static_cast<float>(var > 1e-8 ? std::sqrt(var) : 1.0);
    }
  };
  stats(d.state, d.state_dim, n.state_mean, n.state_std);
  if (model.relative_dims == 0) {
    stats(d.action, d.action_dim, n.action_mean, n.action_std);
    return n;
  }
  // Relative targets: over every row of every frame's chunk, as the model sees them.
  std::vector<float> rows(static_cast<size_t>(d.frames * model.horizon * d.action_dim));
  for (int64_t f = 0; f < d.frames; ++f)
    for (int64_t j = 0; j < model.horizon; ++j)
      TargetRow(d, model.relative_dims, f, j, rows.data() + (f * model.horizon + j) * d.action_dim);
  stats(rows, d.action_dim, n.action_mean, n.action_std);
  return n;
}

std::string AxisOf(const std::string& name) {
  if (name.size() >= 2 && (name[name.size() - 2] == '.' || name[name.size() - 2] == '_'))
    return name.substr(name.size() - 1);
  return "";
}

// What meta/demian_script.jsonl (demian sample's ground truth, copied by demian mix) says of the
// demonstrations' noise injection (demian sample --noise): {"noise": the largest standard
// deviation, "noise_episodes": episodes recorded with noise}; null when the file is absent.
nlohmann::json DemonstrationNoise(const std::string& dataset) {
  std::ifstream in(fs::path(dataset) / "meta/demian_script.jsonl");
  if (!in) return nullptr;
  double noise = 0;
  int64_t episodes = 0;
  std::string line;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_object() || !j.contains("noise") || !j["noise"].is_number()) continue;
    const double n = j["noise"].get<double>();
    if (n > 0) ++episodes;
    noise = std::max(noise, n);
  }
  return {{"noise", noise}, {"noise_episodes", episodes}};
}

double LearningRate(const TrainOptions& o, int64_t step) { return WarmupCosine(o.lr, o.warmup, o.steps, step); }

Status CheckOptions(const TrainOptions& o) {
  if (o.dataset.empty()) return Status::InvalidArgument("--dataset is required");
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.steps < 1) return Status::InvalidArgument("--steps must be at least 1");
  if (o.batch < 1 || o.batch > 4096) return Status::InvalidArgument("--batch must be in [1, 4096]");
  if (!(o.lr > 0) || o.lr > 1) return Status::InvalidArgument("--lr must be in (0, 1]");
  if (o.weight_decay < 0) return Status::InvalidArgument("--weight-decay must be >= 0");
  if (o.warmup < 0) return Status::InvalidArgument("--warmup must be >= 0");
  if (o.lambda_lm < 0) return Status::InvalidArgument("--lambda-lm must be >= 0");
  if (o.threads < 0) return Status::InvalidArgument("--threads must be >= 0");
  if (o.shift < 0 || o.shift > 32) return Status::InvalidArgument("--shift must be in [0, 32]");
  if (o.relative_actions < -1) return Status::InvalidArgument("--relative-actions must be >= 0 (or -1: auto)");
  if (o.stop_at < 0) return Status::InvalidArgument("--stop-at must be >= 0");
  if (o.checkpoint_every < 1 || o.log_every < 1) return Status::InvalidArgument("--checkpoint-every and --log-every must be >= 1");
  return Status::Ok();
}

}  // namespace

ModelConfig RecipeModel() {
  ModelConfig m;
  m.encoder = ModelConfig::kMergedGrid;
  m.image_grid = 4;
  m.width = m.expert_width = 64;
  m.layers = 2;
  m.history = 1;
  return m;
}

int RelativeActionDims(const std::vector<std::string>& state_names, const std::vector<std::string>& action_names) {
  int n = 0;
  for (size_t i = 0; i < state_names.size() && i < action_names.size(); ++i) {
    std::string s = state_names[i], a = action_names[i];
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
    std::transform(a.begin(), a.end(), a.begin(), [](unsigned char c) { return std::tolower(c); });
    if (s.find("grip") != std::string::npos || a.find("grip") != std::string::npos) break;
    if (s != a && (AxisOf(s).empty() || AxisOf(s) != AxisOf(a))) break;
    ++n;
  }
  return n;
}

void ConfigureThreads(int threads) {
  KeepFreedMemory();  // learn/runtime.h: LibTorch's per-step buffers stay mapped
  torch::set_num_threads(ResolveThreads(threads));
  // OpenBLAS's own pool: one thread (learn/runtime.h). Looked up at run time, so any BLAS works.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) set(1);
}

Result<TrainSummary> Train(const TrainOptions& o) {
  DEMIAN_RETURN_IF_ERROR(CheckOptions(o));
  const int threads = ResolveThreads(o.threads);
  ConfigureThreads(threads);
  const auto t0 = std::chrono::steady_clock::now();

  CheckpointMeta base;
  std::string init_weights;
  if (!o.init.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(base, ReadCheckpointMeta(o.init));
    DEMIAN_ASSIGN_OR_RETURN(init_weights, LatestStepDir(o.init));
  }
  const int image_size = o.init.empty() ? o.model.image_size : base.model.image_size;
  DEMIAN_ASSIGN_OR_RETURN(Demos demos, LoadDemos(o.dataset, DemoOptions{image_size, o.max_episodes, threads}));
  CheckpointMeta meta;
  nlohmann::json init = nullptr;
  if (!o.init.empty()) {
    if (base.cameras != demos.cameras || base.model.state_dim != demos.state_dim ||
        base.model.action_dim != demos.action_dim)
      return Status::InvalidArgument("--init " + o.init + ": the base was trained on other cameras, state or action sizes than " +
                                     o.dataset + "'s");
    meta.model = base.model;
    meta.vocab = base.vocab.Extended(demos.prompts);
    meta.model.vocab_size = meta.vocab.size();
    meta.norm = base.norm;
    meta.tasks = base.tasks;
    for (const auto& t : demos.tasks)
      if (std::find(meta.tasks.begin(), meta.tasks.end(), t) == meta.tasks.end()) meta.tasks.push_back(t);
    DEMIAN_ASSIGN_OR_RETURN(auto base_state, ReadJson(fs::path(init_weights) / "state.json"));
    init = {{"checkpoint", fs::absolute(init_weights).lexically_normal().string()},
            {"step", base_state.value("step", int64_t{0})}};
  } else {
    meta.model = o.model;
    meta.model.cameras = static_cast<int>(demos.cameras.size());
    meta.model.state_dim = demos.state_dim;
    meta.model.action_dim = demos.action_dim;
    meta.vocab = Vocab::Build(demos.prompts);
    meta.model.vocab_size = meta.vocab.size();
    meta.model.expert_width = meta.model.width;
    meta.model.relative_dims = o.relative_actions >= 0 ? o.relative_actions
                                                       : RelativeActionDims(demos.state_names, demos.action_names);
    meta.tasks = demos.tasks;
  }
  DEMIAN_RETURN_IF_ERROR(meta.model.Validate());
  meta.cameras = demos.cameras;
  meta.observation_keys = CameraObservationKeys(demos.cameras);
  if (o.init.empty()) meta.norm = ComputeNormaliser(demos, meta.model);
  meta.train = {{"dataset", fs::absolute(o.dataset).lexically_normal().string()},
                {"frames", demos.frames},
                {"episodes", demos.episode_start.size()},
                {"prompts", demos.prompts.size()},
                {"steps", o.steps},
                {"batch", o.batch},
                {"lr", o.lr},
                {"weight_decay", o.weight_decay},
                {"warmup", o.warmup},
                {"lambda_lm", o.lambda_lm},
                {"shift", o.shift},
                {"demonstrations", DemonstrationNoise(o.dataset)},
                {"seed", o.seed},
                {"threads", threads},
                {"fixed_batch", o.fixed_batch},
                {"max_episodes", o.max_episodes},
                {"log_every", o.log_every},
                {"checkpoint_every", o.checkpoint_every},
                {"init", init}};
  const nlohmann::json meta_json = meta.ToJson();

  const fs::path out = o.out;
  DEMIAN_RETURN_IF_ERROR(PrepareCheckpointDir(out, meta_json));

  TrainSummary sum;
  sum.frames = demos.frames;
  sum.episodes = static_cast<int64_t>(demos.episode_start.size());
  sum.prompts = static_cast<int64_t>(demos.prompts.size());
  sum.vocab = meta.vocab.size();
  try {
    torch::manual_seed(o.seed);
    Vla model(meta.model);
    for (const auto& p : model->parameters()) sum.parameters += p.numel();
    torch::optim::AdamW optimizer(model->parameters(), torch::optim::AdamWOptions(o.lr)
                                                            .betas({0.9, 0.95})
                                                            .weight_decay(o.weight_decay));
    int64_t start = 0;
    if (auto latest = LatestStepDir(out.string()); latest.ok()) {
      DEMIAN_ASSIGN_OR_RETURN(auto state, ReadJson(fs::path(*latest) / "state.json"));
      torch::load(model, (fs::path(*latest) / "model.pt").string());
      torch::load(optimizer, (fs::path(*latest) / "optimizer.pt").string());
      start = state.value("step", int64_t{0});
      sum.resumed_from = start;
      spdlog::info("resuming from {} (step {})", *latest, start);
    } else if (!init_weights.empty()) {
      // The base's parameters, into a model whose vocabulary may have grown: the embedding's
      // first rows are the base's, new words keep their random initialisation.
      Vla from(base.model);
      torch::load(from, (fs::path(init_weights) / "model.pt").string());
      torch::NoGradGuard no_grad;
      auto target = model->named_parameters();
      for (const auto& p : from->named_parameters()) {
        torch::Tensor* t = target.find(p.key());
        if (t == nullptr) return Status::Internal("--init: the model has no parameter " + p.key());
        if (t->sizes() == p.value().sizes()) {
          t->copy_(p.value());
        } else if (t->dim() == 2 && p.value().dim() == 2 && t->size(1) == p.value().size(1) &&
                   t->size(0) > p.value().size(0)) {
          t->slice(0, 0, p.value().size(0)).copy_(p.value());
        } else {
          return Status::Internal("--init: parameter " + p.key() + " has another shape in the base");
        }
      }
      spdlog::info("starting from {}'s weights ({} words added to its {})", init_weights,
                   meta.vocab.size() - base.vocab.size(), base.vocab.size());
    }
    BatchBuilder builder(demos, meta, o.shift);
    std::ofstream log(out / "train_log.jsonl", std::ios::app);
    double acc_loss = 0, acc_flow = 0, acc_cap = 0;
    int64_t acc_n = 0;
    auto window_start = std::chrono::steady_clock::now();
    int64_t window_steps = 0;
    const auto run_start = window_start;
    bool first_report = true;
    model->train();
    const int64_t end = o.stop_at > 0 ? std::min(o.steps, o.stop_at) : o.steps;
    for (int64_t step = start; step < end; ++step) {
      Batch batch = builder.Sample(o.seed, o.fixed_batch ? 0 : step, o.batch);
      torch::manual_seed(o.seed * 1000003ull + static_cast<uint64_t>(step) + 1);
      const double lr = LearningRate(o, step);
      for (auto& group : optimizer.param_groups())
        static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
      Losses losses = ComputeLosses(model, batch, o.lambda_lm);
      optimizer.zero_grad();
      losses.total.backward();
      torch::nn::utils::clip_grad_norm_(model->parameters(), 1.0);
      optimizer.step();
      acc_loss += losses.total.item<double>();
      acc_flow += losses.flow.item<double>();
      acc_cap += losses.caption.item<double>();
      ++acc_n;
      ++window_steps;
      const int64_t done = step + 1;
      if (done % o.log_every == 0 || done == end) {
        auto now = std::chrono::steady_clock::now();
        double dt = std::chrono::duration<double>(now - window_start).count();
        TrainProgress p;
        p.step = done;
        p.steps = o.steps;
        p.loss = acc_loss / acc_n;
        p.flow = acc_flow / acc_n;
        p.caption = acc_cap / acc_n;
        p.lr = lr;
        p.steps_per_s = dt > 0 ? window_steps / dt : 0;
        p.samples_per_s = p.steps_per_s * o.batch;
        p.elapsed_s = std::chrono::duration<double>(now - t0).count();
        if (first_report) sum.first_loss = p.loss;
        first_report = false;
        sum.last_loss = p.loss;
        nlohmann::json line = {{"step", p.step}, {"loss", p.loss}, {"flow", p.flow}, {"caption", p.caption},
                               {"lr", p.lr}, {"steps_per_s", p.steps_per_s}, {"samples_per_s", p.samples_per_s}};
        log << line.dump() << "\n";
        log.flush();
        if (o.on_progress) o.on_progress(p);
        acc_loss = acc_flow = acc_cap = 0;
        acc_n = 0;
        window_steps = 0;
        window_start = now;
      }
      if (done % o.checkpoint_every == 0 || done == end) {
        nlohmann::json state = {{"step", done}, {"loss", sum.last_loss}};
        DEMIAN_RETURN_IF_ERROR(SaveCheckpoint(out, done, model.ptr(), optimizer, state));
        sum.checkpoint = (out / StepName(done)).string();
      }
    }
    const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
    sum.steps = std::max(start, end);
    sum.samples_per_s = run_s > 0 && end > start ? (end - start) * static_cast<double>(o.batch) / run_s : 0;
    if (sum.checkpoint.empty()) {
      auto latest = LatestStepDir(out.string());
      if (latest.ok()) sum.checkpoint = *latest;
    }
  } catch (const std::exception& e) {
    return Status::Internal(std::string("LibTorch: ") + e.what());
  }
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

}  // namespace demian::learn
