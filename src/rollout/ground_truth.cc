#include "rollout/ground_truth.h"

#include <filesystem>

#include "backend/kinematic.h"
#include "dataset/ep_meta.h"
#include "sample/sample.h"

namespace demian::rollout {

Result<GroundTruth> GroundTruth::Create() {
  GroundTruth g;
  DEMIAN_ASSIGN_OR_RETURN(g.backend_, backend::MakeKinematicBackend());
  const std::string preset = (std::filesystem::path(dataset::PresetsDir()) / "demian_sample.json").string();
  DEMIAN_ASSIGN_OR_RETURN(g.embodiment_, dataset::LoadEmbodiment(preset));
  return g;
}

Result<std::string> GroundTruth::Annotate(sample::Simulator& sim, const sample::AtomicTask& task, int task_index,
                                          const sample::Layout& layout, int fps, const std::string& aspect) {
  const sample::Plan plan = sample::MakePlan(task.goal, layout, layout.home, 1.0, fps);
  dataset::FrameData frames;
  frames.state_dim = 4;
  frames.action_dim = 4;
  DEMIAN_RETURN_IF_ERROR(sim.Run(layout, plan, fps, [&](const sample::FrameRecord& r, mjData*) -> Status {
    frames.timestamp.push_back(r.time);
    for (int k = 0; k < 3; ++k) frames.state.push_back(static_cast<float>(r.eef[k]));
    frames.state.push_back(static_cast<float>(r.opening));
    for (int k = 0; k < 3; ++k) frames.action.push_back(static_cast<float>(r.target[k]));
    frames.action.push_back(static_cast<float>(r.command));
    frames.task_index.push_back(task_index);
    return Status::Ok();
  }));
  frames.frames = static_cast<int64_t>(frames.timestamp.size());
  const dataset::EpisodeMeta meta =
      dataset::ParseRoboCasaEpMeta(nlohmann::json::parse(sample::EpisodeMetaJson(0, task_index, task, layout).dump()));
  segment::Segment seg;
  seg.id = "eval";
  seg.from = 0;
  seg.to = frames.frames;
  seg.task = task.text;
  seg.label = task.text;
  backend::AnnotationRequest req;
  req.segment = &seg;
  req.aspects = {aspect};
  req.frames = &frames;
  req.metadata = &meta;
  req.embodiment = &embodiment_;
  req.episode_labels = {task.text};
  backend::AnnotationReply reply;
  backend_->Submit(std::move(req), [&](backend::AnnotationReply r) { reply = std::move(r); });
  backend_->Drain();
  auto it = reply.results.find(aspect);
  if (it == reply.results.end()) return Status::Internal("kinematic backend gave no " + aspect + " result");
  if (it->second.status != backend::AnnotationStatus::kOk)
    return Status::InvalidArgument("kinematic " + aspect + " for '" + task.text + "': " +
                                   backend::StatusName(it->second.status) + " " + it->second.error);
  return it->second.text;
}

}  // namespace demian::rollout
