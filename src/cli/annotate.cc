// demian annotate — the main job: dense four-aspect annotation into a DuckDB store.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <sstream>

#include "annotate/job.h"
#include "backend/kinematic.h"
#include "backend/openai.h"
#include "cli/command.h"

namespace {

std::vector<std::string> SplitComma(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

int RunAnnotate(int argc, char** argv) {
  CLI::App app{"Annotate every segment of a dataset along the four DeMiAn aspects.\n"
               "Results go to a DuckDB store; rerunning skips what is done.",
               "demian annotate"};
  demian::annotate::JobOptions o;
  std::string backend_name = "kinematic", aspects = "physical_motion,scene_composition,arm_pose,reasoning";
  std::string strategy = "labels", mode = "per-aspect", shard = "0/1", frame_size;
  demian::backend::OpenAiOptions oa;
  bool quiet = false;
  app.add_option("dataset", o.dataset, "Dataset directory (LeRobot) or file (HDF5)")->required();
  app.add_option("--store", o.store, "Annotation store (DuckDB file), created if absent")->required();
  app.add_option("--backend", backend_name, "kinematic (embedded, no server) | openai (OpenAI-compatible VLM server)")
      ->check(CLI::IsMember({"kinematic", "openai"}));
  app.add_option("--endpoint", oa.endpoints,
                 "Server base URL as OpenAI clients take it, e.g. http://127.0.0.1:8000/v1 (repeatable)");
  app.add_option("--model", oa.model, "Model name sent to the server and recorded per annotation");
  app.add_option("--aspects", aspects, "Comma-separated aspects");
  app.add_option("--prompts", o.prompts, "robot | egocentric | DIR (default: by dataset format)");
  std::string layout = "shared";
  app.add_option("--prompt-layout", layout,
                 "shared: the aspect definitions in the system text, the aspect to answer last (prefix-cache "
                 "friendly) | inline: each call's own definition last (stores annotated before 'shared')")
      ->check(CLI::IsMember({"shared", "inline"}));
  app.add_option("--frames", o.frames, "Frames sampled per segment")->check(CLI::Range(1, 64));
  app.add_option("--frame-size", frame_size, "Resize sampled frames to WxH (default: native)");
  app.add_option("--camera", o.camera, "Camera key (default: the first present camera)");
  app.add_option("--strategy", strategy, "Segmentation: episode | labels | gripper")
      ->check(CLI::IsMember({"episode", "labels", "gripper"}));
  app.add_option("--embodiment", o.embodiment, "Embodiment preset name or JSON file (default: auto)");
  app.add_option("--state-key", o.open.state_key, "LeRobot feature to read as the state (default: detected)");
  app.add_option("--action-key", o.open.action_key, "LeRobot feature to read as the action (default: detected)");
  app.add_option("--concurrency", oa.concurrency, "Requests in flight (openai)")->check(CLI::Range(1, 1024));
  app.add_option("--mode", mode, "per-aspect (one call per aspect) | joint (one call, four fields)")
      ->check(CLI::IsMember({"per-aspect", "joint"}));
  app.add_option("--max-sentences", o.max_sentences, "Sentence cap per annotation")->check(CLI::Range(1, 10));
  app.add_option("--shard", shard, "I/N: annotate the I-th of N hash partitions of the segments");
  app.add_flag("--retry-failed", o.retry_failed, "Redo annotations stored as failed");
  app.add_option("--api-key-env", oa.api_key_env, "Environment variable holding the API key");
  app.add_flag("--no-thinking", oa.no_thinking, "Send chat_template_kwargs.enable_thinking=false");
  app.add_option("--timeout", oa.timeout_s, "Seconds per request attempt");
  app.add_option("--max-attempts", oa.max_attempts, "HTTP attempts per request");
  app.add_option("--max-tokens", oa.max_tokens, "max_tokens per request");
  app.add_option("--limit", o.limit_segments, "Annotate at most this many segments (for a trial run)");
  app.add_option("--block-segments", o.block_segments,
                 "Segments of this shard planned at a time (memory per block vs one store scan per block)")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 30));
  app.add_option("--commit-ms", o.commit_ms,
                 "Group-commit window: replies are committed together at most this many ms after the first "
                 "(a kill -9 loses at most these; shorter costs more CPU per reply)")
      ->check(CLI::Range(int64_t{1}, int64_t{60000}))
      ->capture_default_str();
  app.add_flag("--quiet,-q", quiet, "No progress output");
  DEMIAN_PARSE(app, argc, argv);

  o.aspects = SplitComma(aspects);
  o.joint = mode == "joint";
  o.prompt_layout = layout == "inline" ? demian::annotate::PromptLayout::kInline : demian::annotate::PromptLayout::kShared;
  o.progress = !quiet;
  auto st = demian::segment::ParseStrategy(strategy);
  if (!st.ok()) return demian::cli::Fail("annotate", st.status());
  o.strategy = *st;
  if (auto s = demian::annotate::ParseShard(shard, &o.shard_index, &o.shard_count); !s.ok())
    return demian::cli::Fail("annotate", s);
  if (!frame_size.empty()) {
    if (std::sscanf(frame_size.c_str(), "%dx%d", &o.frame_width, &o.frame_height) != 2 || o.frame_width < 8 ||
        o.frame_height < 8 || o.frame_width > 4096 || o.frame_height > 4096)
      return demian::cli::Fail("annotate", demian::Status::InvalidArgument("--frame-size must be WxH, e.g. 448x448"));
  }

  std::unique_ptr<demian::backend::Backend> backend;
  if (backend_name == "kinematic") {
    auto b = demian::backend::MakeKinematicBackend();
    if (!b.ok()) return demian::cli::Fail("annotate", b.status());
    backend = std::move(b).value();
  } else {
    if (oa.endpoints.empty())
      return demian::cli::Fail("annotate", demian::Status::InvalidArgument(
                                               "--backend openai needs --endpoint URL (e.g. http://127.0.0.1:8000/v1)"));
    if (oa.model.empty())
      return demian::cli::Fail("annotate", demian::Status::InvalidArgument("--backend openai needs --model NAME"));
    auto b = demian::backend::MakeOpenAiBackend(oa);
    if (!b.ok()) return demian::cli::Fail("annotate", b.status());
    backend = std::move(b).value();
    // Enough episodes in flight to keep `concurrency` requests busy.
    o.max_episodes_in_flight = std::max(4, oa.concurrency / 2);
  }
  auto summary = demian::annotate::RunAnnotateJob(o, *backend);
  if (!summary.ok()) return demian::cli::Fail("annotate", summary.status());
  const auto& s = *summary;
  std::fprintf(stderr,
               "annotate: %lld ok, %lld failed, %lld unavailable, %lld abstained, %lld skipped (already done); "
               "%lld calls, tokens %lld in / %lld out (%lld cached), %.2e FLOPs, $%.4f, %.1f s, %.1f calls/s\n",
               static_cast<long long>(s.ok), static_cast<long long>(s.failed), static_cast<long long>(s.unavailable),
               static_cast<long long>(s.abstained), static_cast<long long>(s.skipped),
               static_cast<long long>(s.calls), static_cast<long long>(s.tokens_in),
               static_cast<long long>(s.tokens_out), static_cast<long long>(s.tokens_cached), s.flops, s.dollars,
               s.wall_seconds, s.wall_seconds > 0 ? static_cast<double>(s.calls) / s.wall_seconds : 0.0);
  if (s.grounding_checked > 0)
    std::fprintf(stderr, "annotate: grounding %lld checked, %lld consistent, %lld contradicted\n",
                 static_cast<long long>(s.grounding_checked), static_cast<long long>(s.grounding_consistent),
                 static_cast<long long>(s.grounding_contradicted));
  std::printf("%s\n", demian::annotate::SummaryJson(s).c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("annotate", "annotate segments along the four aspects into a store (the main job)", RunAnnotate);
