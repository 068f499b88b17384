#include "rollout/reference_policy.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <vector>

#include "dataset/dataset.h"
#include "rollout/protocol.h"
#include "sample/scene.h"
#include "serve/openpi_codec.h"

namespace demian::rollout {

int MatchPrompt(const sample::TaskSuite& suite, const std::string& prompt) {
  int best = -1;
  size_t best_at = std::string::npos;
  for (size_t k = 0; k < suite.atomic.size(); ++k) {
    size_t at = prompt.find(suite.atomic[k].text);
    if (at == std::string::npos) continue;
    if (best < 0 || at < best_at || (at == best_at && suite.atomic[k].text.size() > suite.atomic[best].text.size())) {
      best = static_cast<int>(k);
      best_at = at;
    }
  }
  return best;
}

namespace {

sample::Vec3 Vec(const std::vector<float>& p, int at) { return {p[at], p[at + 1], p[at + 2]}; }

// The object positions the expert plans with, from the privileged vector.
sample::Layout LayoutFromPrivileged(const std::vector<float>& p) {
  sample::Layout l;
  const int cubes[2] = {kPrivRedCube, kPrivBlueCube};
  const int pads[2] = {kPrivGreenPad, kPrivYellowPad};
  for (int k = 0; k < 2; ++k) {
    l.cube[k] = Vec(p, cubes[k]);
    l.cube_present[k] = std::isfinite(p[cubes[k]]);
    l.pad[k] = Vec(p, pads[k]);
    l.pad_present[k] = std::isfinite(p[pads[k]]);
  }
  l.drawer_open = p[kPrivDrawerOpen];
  const sample::Vec3 handle = Vec(p, kPrivHandle);
  // Inverse of Layout::HandleCentre.
  l.cabinet = {handle[0] + 0.145 + l.drawer_open, handle[1], 0.0};
  l.button = Vec(p, kPrivButton);
  return l;
}

class ExpertSession : public PolicySession {
 public:
  ExpertSession(const sample::TaskSuite& suite, const ExpertOptions& o) : suite_(suite), options_(o) {}

  Result<std::string> Answer(std::string_view request) override {
    DEMIAN_ASSIGN_OR_RETURN(ObservationView obs, ParseObservation(request));
    if (obs.privileged.size() < static_cast<size_t>(kPrivilegedDim))
      return Status::InvalidArgument("the scripted expert needs \"observation/privileged\" (run demian eval --privileged)");
    if (obs.state.size() < static_cast<size_t>(kStateDim))
      return Status::InvalidArgument("the scripted expert needs \"observation/state\" float32[4]");
    const sample::Vec3 eef = {obs.state[0], obs.state[1], obs.state[2]};
    const int task = MatchPrompt(suite_, obs.prompt);
    if (task != task_ || !plan_) {
      task_ = task;
      plan_.reset();
      t_ = 0;
      if (task >= 0) {
        const double gripper = obs.state[3] > 0.5 ? 1.0 : 0.0;
        plan_ = sample::MakePlan(suite_.atomic[task].goal, LayoutFromPrivileged(obs.privileged), eef, gripper,
                                 options_.fps);
      } else {
        hold_ = eef;
        hold_gripper_ = obs.state[3] > 0.5 ? 1.0 : 0.0;
      }
    }
    std::vector<Action> actions(static_cast<size_t>(options_.horizon));
    for (int i = 0; i < options_.horizon; ++i) {
      if (plan_) {
        plan_->CommandAt(static_cast<double>(t_ + i + 1), &actions[i].target, &actions[i].gripper);
      } else {
        actions[i].target = hold_;
        actions[i].gripper = hold_gripper_;
      }
    }
    t_ += options_.replan_steps;
    const bool done = plan_ && t_ >= plan_->frames();
    return EncodeActions(actions, done, obs.prompt);
  }

 private:
  const sample::TaskSuite& suite_;
  ExpertOptions options_;
  int task_ = -2;
  std::optional<sample::Plan> plan_;
  int t_ = 0;
  sample::Vec3 hold_{};
  double hold_gripper_ = 1.0;
};

class RandomSession : public PolicySession {
 public:
  RandomSession(uint64_t seed, int horizon) : rng_(seed), horizon_(horizon) {}
  Result<std::string> Answer(std::string_view request) override {
    DEMIAN_ASSIGN_OR_RETURN(ObservationView obs, ParseObservation(request));
    Action a;
    a.target = {rng_.Uniform(0.2, 0.7), rng_.Uniform(-0.4, 0.4), rng_.Uniform(0.05, 0.30)};
    a.gripper = rng_.Uniform(0, 1) < 0.5 ? 0.0 : 1.0;
    return EncodeActions(std::vector<Action>(static_cast<size_t>(horizon_), a), std::nullopt, obs.prompt);
  }

 private:
  sample::Rng rng_;
  int horizon_;
};

class ReplaySession : public PolicySession {
 public:
  ReplaySession(const sample::TaskSuite& suite, const std::vector<ReplayEpisode>& episodes, const ExpertOptions& o)
      : suite_(suite), episodes_(episodes), options_(o) {}

  Result<std::string> Answer(std::string_view request) override {
    DEMIAN_ASSIGN_OR_RETURN(ObservationView obs, ParseObservation(request));
    if (obs.state.size() < static_cast<size_t>(kStateDim))
      return Status::InvalidArgument("the replay policy needs \"observation/state\" float32[4]");
    if (episode_ == nullptr) {
      const int task = MatchPrompt(suite_, obs.prompt);
      double best = 1e9;
      for (const auto& e : episodes_) {
        if (e.task != task) continue;
        double d = 0;
        for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(e.start[k] - obs.state[k]));
        if (d < best) best = d, episode_ = &e;
      }
      if (episode_ == nullptr || best > 1e-3)
        return Status::InvalidArgument(
            "no demonstration of this prompt's task starts at the observed end-effector position (evaluate the "
            "dataset's layouts: demian eval --training-layouts --first-seed SEED --tasks (those of demian sample))");
    }
    const auto& rows = episode_->actions;
    std::vector<Action> actions(static_cast<size_t>(options_.horizon));
    for (int i = 0; i < options_.horizon; ++i)
      actions[i] = rows[static_cast<size_t>(std::min<int64_t>(t_ + i, static_cast<int64_t>(rows.size()) - 1))];
    t_ += options_.replan_steps;
    return EncodeActions(actions, t_ >= static_cast<int64_t>(rows.size()), obs.prompt);
  }

 private:
  const sample::TaskSuite& suite_;
  const std::vector<ReplayEpisode>& episodes_;
  ExpertOptions options_;
  const ReplayEpisode* episode_ = nullptr;
  int64_t t_ = 0;
};

}  // namespace

Result<std::vector<ReplayEpisode>> LoadReplayEpisodes(const sample::TaskSuite& suite, const std::string& path) {
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(path));
  std::vector<ReplayEpisode> out;
  for (const auto& ep : ds->episodes()) {
    if (ep.length <= 0) continue;
    ReplayEpisode r;
    r.index = ep.index;
    r.task = suite.FindAtomic(ep.task);
    if (r.task < 0)
      return Status::InvalidArgument(path + ": episode " + std::to_string(ep.index) + " has task '" + ep.task +
                                     "', which is not an atomic task of " + suite.path);
    DEMIAN_ASSIGN_OR_RETURN(auto fd, ds->ReadFrames(ep.index));
    if (fd.state_dim < kStateDim || fd.action_dim < kActionDim || fd.frames < 1)
      return Status::InvalidArgument(path + ": episode " + std::to_string(ep.index) +
                                     " lacks a 4-column observation.state or action");
    for (int k = 0; k < 3; ++k) r.start[k] = fd.State(0, k);
    for (int64_t f = 0; f < fd.frames; ++f) {
      Action a;
      for (int k = 0; k < 3; ++k) a.target[k] = fd.Action(f, k);
      a.gripper = fd.Action(f, 3);
      r.actions.push_back(a);
    }
    out.push_back(std::move(r));
  }
  if (out.empty()) return Status::InvalidArgument(path + ": no episode with frames");
  return out;
}

std::unique_ptr<PolicySession> MakeReplaySession(const sample::TaskSuite& suite,
                                                 const std::vector<ReplayEpisode>& episodes,
                                                 const ExpertOptions& options) {
  return std::make_unique<ReplaySession>(suite, episodes, options);
}

std::unique_ptr<PolicySession> MakeExpertSession(const sample::TaskSuite& suite, const ExpertOptions& options) {
  return std::make_unique<ExpertSession>(suite, options);
}

std::unique_ptr<PolicySession> MakeRandomSession(uint64_t seed, int horizon) {
  return std::make_unique<RandomSession>(seed, horizon);
}

serve::OpenpiServerOptions ReferenceServerOptions(const std::string& name) {
  serve::OpenpiServerOptions o;
  o.name = name;
  msgpack::sbuffer mb;
  serve::Packer pk(mb);
  pk.pack_map(1);
  serve::PackStr(pk, "policy");
  serve::PackStr(pk, name);
  o.metadata.assign(mb.data(), mb.size());
  return o;
}

}  // namespace demian::rollout
