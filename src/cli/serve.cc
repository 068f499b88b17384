// `demian serve`: the asynchronous instructor proxy in front of an openpi policy server.

#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli/command.h"
#include "common/log.h"
#include "serve/setup.h"

namespace {

using namespace demian;
using namespace demian::serve;

int RunServe(int argc, char** argv) {
  CLI::App app{"Asynchronous instructor proxy for openpi policy servers: point the robot client at --listen\n"
               "instead of its policy server; requests and replies are relayed unchanged except the prompt."};
  ServeSettings s;
  app.add_option("--upstream", s.upstream, "openpi policy server, ws://HOST:PORT")->required();
  app.add_option("--listen", s.listen, "address to listen on, HOST:PORT (port 0 = any free port)")->capture_default_str();
  app.add_option("--instructor", s.instructor,
                 "instruction source: embedded | learned | openai | fixed:ASPECT | random | text:TEXT (needed unless --mode off)");
  app.add_option("--instructor-endpoint", s.endpoint, "openai: base URL of the chat-completions server, e.g. http://127.0.0.1:8002/v1");
  app.add_option("--instructor-model", s.model, "openai: model name");
  app.add_option("--instructor-api-key-env", s.key_env, "openai: environment variable holding the API key")->capture_default_str();
  app.add_option("--instructor-system-prompt", s.system_prompt, "openai: optional system message");
  app.add_option("--instructor-timeout", s.instructor_timeout_s, "seconds to wait for an answer (sync waits at most this)")
      ->capture_default_str();
  app.add_option("--instructor-attempts", s.instructor_attempts,
                 "openai, learned: HTTP requests per question (retries back off or honour Retry-After; an "
                 "answer after --instructor-timeout comes too late)")
      ->capture_default_str();
  app.add_option("--instructor-delay-ms", s.delay_ms, "text: answer latency in milliseconds")->capture_default_str();
  app.add_option("--store", s.store, "annotation store (embedded, fixed:ASPECT, random)");
  app.add_option("--rewards", s.rewards, "reward table (embedded)");
  app.add_option("--checkpoint", s.checkpoint, "learned: demian train-instructor checkpoint (served by a child demian-learn)");
  app.add_option("--seed", s.seed, "seed of the random source")->capture_default_str();
  app.add_option("--image-keys", s.image_keys, "comma-separated observation keys of the instructor's frames (default: "
                                               "the first three uint8 image arrays)");
  app.add_option("--mode", s.mode, "async | sync | off")->capture_default_str();
  app.add_option("--phases", s.phases_path, "JSON file mapping each composite task to its atomic instructions");
  app.add_option("--composite", s.composite, "fix | dynamic | dynamic-instructor")->capture_default_str();
  app.add_option("--done-key", s.done_key, "reply key of the policy's done-flag (phase trigger)");
  app.add_option("--done-threshold", s.done_threshold, "done-flag threshold")->capture_default_str();
  app.add_option("--trigger-key", s.trigger_key, "observation key of a boolean phase condition");
  app.add_flag("--trigger-any", s.trigger_any, "with both triggers configured, either one suffices (default: both)");
  app.add_option("--replan-steps", s.replan_steps, "actions the client executes per request (default: the reply's horizon)");
  app.add_option("--metrics", s.metrics, "append one JSON line per episode to this file");
  app.add_option("--max-frame-bytes", s.max_frame_bytes, "largest websocket message accepted")->capture_default_str();
  app.add_option("--threads", s.threads, "network threads")->capture_default_str();
  app.add_option("--api-key-env", s.api_key_env, "require clients to send the key in this environment variable "
                                                 "(header Authorization: Api-Key KEY, or Api-Key: KEY)");
  app.add_option("--upstream-api-key-env", s.upstream_key_env, "send the key in this environment variable upstream");
  app.add_option("--reset-key", s.reset_key, "observation key that starts a new episode (removed before forwarding)")
      ->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);

  auto setup = PrepareServe(s);
  if (!setup.ok()) return cli::Fail("serve", setup.status());
  ProxyOptions& po = setup->proxy;
  if (setup->source) spdlog::info("instructor: {}", setup->source->Describe());

  cli::BlockTerminationSignals();  // before any thread starts

  auto proxy = Proxy::Start(po, std::move(setup->source));
  if (!proxy.ok()) return cli::Fail("serve", proxy.status());
  nlohmann::json ready = {{"event", "listening"}, {"host", po.listen_host}, {"port", (*proxy)->port()},
                          {"upstream", s.upstream}, {"mode", s.mode}};
  std::printf("%s\n", ready.dump().c_str());
  std::fflush(stdout);
  spdlog::info("listening on {}:{} -> {} (mode {})", po.listen_host, (*proxy)->port(), s.upstream, s.mode);

  const int sig = cli::WaitForTerminationSignal();
  spdlog::info("signal {}: shutting down", sig);
  (*proxy)->Stop();
  nlohmann::json summary = (*proxy)->Summary();
  std::printf("%s\n", summary.dump().c_str());
  std::fflush(stdout);
  spdlog::info("{} episodes, {} requests; injected step mean {:.1f} / median {:.1f}; instructor latency mean {:.2f} s; "
               "proxy overhead p50 {:.3f} ms, p99 {:.3f} ms",
               summary["episodes"].get<int64_t>(), summary["requests"].get<int64_t>(),
               summary["injected_step"]["mean"].get<double>(), summary["injected_step"]["median"].get<double>(),
               summary["instructor_latency_s"]["mean"].get<double>(), summary["overhead_ms"]["p50"].get<double>(),
               summary["overhead_ms"]["p99"].get<double>());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("serve", "asynchronous instructor proxy in front of an openpi policy server", RunServe);
