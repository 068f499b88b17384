#include "serve/store_source.h"

#include <mutex>
#include <random>

#include <spdlog/spdlog.h>

#include "common/aspects.h"
#include "instruct/instructor.h"
#include "results/rewards.h"
#include "serve/instructor_reply.h"
#include "serve/source_worker.h"

namespace demian::serve {

namespace {

class StoreSource : public InstructionSource {
 public:
  enum class Kind { kEmbedded, kFixed, kRandom };
  StoreSource(Kind kind, std::string aspect, uint64_t seed, std::string store,
              std::shared_ptr<const instruct::EmbeddedInstructor> instructor)
      : kind_(kind), aspect_(std::move(aspect)), rng_(seed), store_(std::move(store)),
        instructor_(std::move(instructor)), worker_(1, 4096) {}

  void Ask(InstructorInput input, InstructorCallback done) override {
    // The proxy asks once per episode (or phase), so the random aspect is drawn here, in the
    // order questions arrive, and logged so a run can be audited.
    std::string aspect = aspect_;
    if (kind_ == Kind::kRandom) {
      std::lock_guard lock(mu_);
      aspect = std::string(kAspects[((rng_() >> 32) * 4) >> 32]);
      spdlog::info("random instructor: question {} ('{}') -> {}", asked_++, input.task, aspect);
    }
    auto shared = std::make_shared<InstructorCallback>(std::move(done));
    auto in = std::make_shared<InstructorInput>(std::move(input));
    if (!worker_.Schedule(std::chrono::steady_clock::now(), [this, shared, in, aspect] {
          // A composite task asked per phase (dynamic-instructor): the answer replaces the
          // prompt, so it is the phase's atomic instruction, then that task's caption.
          std::string task = in->task, instruction;
          if (in->phase >= 0) {
            auto atomic = instructor_->PhaseTask(in->task, in->phase, in->phase_count);
            if (!atomic) {
              spdlog::warn("{}: '{}' does not split into {} known tasks; phase {} abstains", Describe(), in->task,
                           in->phase_count, in->phase + 1);
              return (*shared)(std::optional<std::string>());
            }
            task = instruction = *atomic;
          }
          auto a = kind_ == Kind::kEmbedded ? instructor_->Ask(task, in->images)
                                            : instructor_->AskFixed(task, in->images, aspect);
          if (!a.ok()) return (*shared)(a.status());
          if (!a->text) return (*shared)(instruction.empty() ? std::optional<std::string>() : std::optional(instruction));
          auto caption = ValidateAnnotation(*a->text);
          if (instruction.empty() || !caption.ok()) return (*shared)(std::move(caption));
          (*shared)(std::optional(caption->has_value() ? instruction + " " + **caption : instruction));
        })) {
      (*shared)(Status::Unavailable(Describe() + ": too many pending questions"));
    }
  }
  std::string Describe() const override {
    const char* k = kind_ == Kind::kEmbedded ? "embedded" : kind_ == Kind::kFixed ? "fixed" : "random";
    return std::string(k) + (kind_ == Kind::kFixed ? ":" + aspect_ : "") + "(" + store_ + ", " +
           std::to_string(instructor_->entries().size()) + " segments)";
  }

 private:
  Kind kind_;
  std::string aspect_;
  std::mutex mu_;
  std::mt19937_64 rng_;
  uint64_t asked_ = 0;
  std::string store_;
  std::shared_ptr<const instruct::EmbeddedInstructor> instructor_;
  SourceWorker worker_;  // last: joined first
};

Result<StoreSource::Kind> KindOf(const std::string& kind) {
  if (kind == "embedded") return StoreSource::Kind::kEmbedded;
  if (kind == "fixed") return StoreSource::Kind::kFixed;
  if (kind == "random") return StoreSource::Kind::kRandom;
  return Status::InvalidArgument("'" + kind + "' is not a store-backed instructor (embedded, fixed:ASPECT, random)");
}

}  // namespace

Result<std::unique_ptr<InstructionSource>> MakeStoreSource(
    const std::string& kind, const std::string& aspect, uint64_t seed, std::string describe,
    std::shared_ptr<const instruct::EmbeddedInstructor> instructor) {
  if (!instructor) return Status::InvalidArgument("no instructor");
  DEMIAN_ASSIGN_OR_RETURN(StoreSource::Kind k, KindOf(kind));
  return std::unique_ptr<InstructionSource>(
      std::make_unique<StoreSource>(k, aspect, seed, std::move(describe), std::move(instructor)));
}

Result<std::unique_ptr<InstructionSource>> MakeStoreSource(const std::string& kind, const std::string& aspect,
                                                           const InstructionSourceOptions& options) {
  DEMIAN_RETURN_IF_ERROR(KindOf(kind).status());
  if (kind == "fixed" && !IsAspect(aspect)) {
    return Status::InvalidArgument("--instructor fixed:ASPECT needs one of physical_motion, scene_composition, "
                                   "arm_pose, reasoning (got '" + aspect + "'); for a constant text use text:TEXT");
  }
  if (options.store_path.empty())
    return Status::InvalidArgument("--instructor " + kind + " needs --store (an annotation store)");
  results::RewardTable table;  // fixed and random need captions only
  if (kind == "embedded") {
    if (options.rewards_path.empty())
      return Status::InvalidArgument("--instructor embedded needs --rewards (rewards.json or RESULTS)");
    DEMIAN_ASSIGN_OR_RETURN(table, results::LoadRewards(options.rewards_path));
  }
  DEMIAN_ASSIGN_OR_RETURN(auto ins, instruct::EmbeddedInstructor::Build(options.store_path, "", std::move(table), {}));
  return MakeStoreSource(kind, aspect, options.seed, options.store_path,
                         std::make_shared<const instruct::EmbeddedInstructor>(std::move(ins)));
}

}  // namespace demian::serve
