// kinematic.cc — the embedded backend: one synchronous answer per request.

#include "backend/kinematic.h"

#include <chrono>
#include <exception>
#include <memory>
#include <string>
#include <utility>

#include "backend/kinematic_fk.h"
#include "backend/reply.h"

namespace demian::backend {
namespace {

AspectResult Ok(std::string text) {
  AspectResult r;
  r.status = AnnotationStatus::kOk;
  r.text = std::move(text);
  return r;
}

AspectResult Unavailable(std::string why) {
  AspectResult r;
  r.status = AnnotationStatus::kUnavailable;
  r.error = std::move(why);
  return r;
}

AspectResult Failed(std::string why) {
  AspectResult r;
  r.status = AnnotationStatus::kFailed;
  r.error = std::move(why);
  return r;
}

class KinematicBackend final : public Backend {
 public:
  explicit KinematicBackend(const KinematicOptions& options) : options_(options) {}

  std::string name() const override { return "kinematic"; }
  std::string model() const override { return kKinematicModel; }
  bool needs_frames() const override { return false; }

  void Submit(AnnotationRequest request, std::function<void(AnnotationReply)> done) override {
    const auto start = std::chrono::steady_clock::now();
    AnnotationReply reply;
    reply.model = kKinematicModel;
    reply.tokens_cached = 0;  // no model, no tokens: known zero, not unknown
    try {
      // Joint-space arms whose link geometry is known: describe the end-effector's path.
      kinematic::FkView fk;
      Answer(kinematic::ApplyForwardKinematics(request, &fk) ? fk.request : request, &reply);
    } catch (const std::exception& e) {
      // Nothing below throws by design; an allocation failure must still yield an answer.
      for (const auto& aspect : request.aspects) reply.results[aspect] = Failed(std::string("kinematic: ") + e.what());
    }
    reply.latency_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    done(std::move(reply));
  }

  void Drain() override {}  // Submit is synchronous: nothing is ever in flight

 private:
  void Answer(const AnnotationRequest& req, AnnotationReply* reply) const {
    if (req.segment == nullptr) {
      for (const auto& aspect : req.aspects) reply->results[aspect] = Failed("kinematic: request has no segment");
      return;
    }
    if (req.max_sentences < 1) {
      for (const auto& aspect : req.aspects) {
        reply->results[aspect] = Failed("kinematic: max_sentences must be at least 1, got " + std::to_string(req.max_sentences));
      }
      return;
    }
    const segment::Segment& seg = *req.segment;
    DescribeOptions opt;
    opt.max_sentences = req.max_sentences;
    opt.object = PickObject(req.metadata, seg.task);
    opt.surface = PickSurface(req.metadata);
    opt.kinematic = options_;

    // The motion analysis feeds physical_motion and, through the gripper events, reasoning.
    std::optional<Result<MotionSummary>> motion;
    auto get_motion = [&]() -> const Result<MotionSummary>* {
      if (req.frames == nullptr || req.embodiment == nullptr) return nullptr;
      if (!motion) {
        double fps = EstimateFps(*req.frames, seg.from, seg.to);
        motion.emplace(DescribeMotion(*req.frames, seg.from, seg.to, *req.embodiment, fps, opt));
      }
      return &*motion;
    };
    const std::string where = "segment " + seg.id + " (episode " + std::to_string(seg.episode) + ", frames [" +
                              std::to_string(seg.from) + ", " + std::to_string(seg.to) + "))";

    for (const auto& aspect : req.aspects) {
      AspectResult r;
      if (aspect == "physical_motion" || aspect == "arm_pose") {
        if (req.frames == nullptr) {
          r = Unavailable("no proprioception was loaded for this episode");
        } else if (req.embodiment == nullptr) {
          r = Unavailable("no embodiment preset says which recorded numbers are the arm and gripper");
        } else if (aspect == "physical_motion") {
          const auto* m = get_motion();
          if (!m->ok()) {
            r = Failed("kinematic: " + where + ": " + m->status().message());
          } else if (!(*m)->available) {
            r = Unavailable((*m)->unavailable_reason);
          } else {
            r = Ok((*m)->text);
          }
        } else {
          double fps = EstimateFps(*req.frames, seg.from, seg.to);
          auto pose = DescribeArmPose(*req.frames, seg.from, seg.to, *req.embodiment, fps, opt);
          if (!pose.ok()) {
            r = Failed("kinematic: " + where + ": " + pose.status().message());
          } else if (!pose->available) {
            r = Unavailable(pose->unavailable_reason);
          } else {
            r = Ok(pose->text);
          }
        }
      } else if (aspect == "reasoning") {
        std::vector<GripperEvent> events;
        bool known = false;
        if (const auto* m = get_motion(); m != nullptr && m->ok() && (*m)->gripper_read) {
          known = true;
          // Only grasps and releases of something say what the segment is for: a gripper that
          // closes on nothing (to press a button) is neither.
          bool holding = (*m)->holding_at_start;
          for (const auto& p : (*m)->phases) {
            if (p.gripper_event == GripperEvent::kCloses && p.grasped) {
              events.push_back(GripperEvent::kCloses);
              holding = true;
            } else if (p.gripper_event == GripperEvent::kOpens) {
              if (holding) events.push_back(GripperEvent::kOpens);
              holding = false;
            }
          }
        }
        r = Ok(DescribeReasoning(seg, req.episode_labels, known ? &events : nullptr, req.max_sentences, opt.object));
      } else if (aspect == "scene_composition") {
        auto scene = DescribeScene(req.metadata, req.max_sentences, options_);
        r = scene ? Ok(*scene)
                  : Unavailable(req.metadata == nullptr
                                    ? "the dataset has no scene metadata for this episode"
                                    : "the episode metadata lists no objects, fixtures or scene");
      } else {
        r = Failed("kinematic: unknown aspect '" + aspect + "'");
      }
      if (r.status == AnnotationStatus::kOk) {
        // The texts are built sentence by sentence; this guards the contract, it should never fire.
        int n = CountSentences(r.text);
        if (r.text.empty() || n < 1 || n > req.max_sentences) {
          r = Failed("kinematic: produced " + std::to_string(n) + " sentences for '" + aspect + "' (max " +
                     std::to_string(req.max_sentences) + "): " + r.text);
        }
      }
      reply->results[aspect] = std::move(r);
    }
  }

  KinematicOptions options_;
};

}  // namespace

Result<std::unique_ptr<Backend>> MakeKinematicBackend(const KinematicOptions& options) {
  if (!(options.rotation_degrees > 0) || options.rotation_degrees >= 180) {
    return Status::InvalidArgument("kinematic: rotation_degrees must be in (0, 180), got " +
                                   std::to_string(options.rotation_degrees));
  }
  if (!(options.minor_axis_fraction >= 0) || options.minor_axis_fraction > 1) {
    return Status::InvalidArgument("kinematic: minor_axis_fraction must be in [0, 1], got " +
                                   std::to_string(options.minor_axis_fraction));
  }
  if (!(options.fallback_fps > 0)) {
    return Status::InvalidArgument("kinematic: fallback_fps must be positive, got " + std::to_string(options.fallback_fps));
  }
  return std::unique_ptr<Backend>(std::make_unique<KinematicBackend>(options));
}

}  // namespace demian::backend
