// `demian serve`: the asynchronous instructor proxy in front of an openpi policy server.
#include <signal.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli/command.h"
#include "common/log.h"
#include "serve/proxy.h"

namespace {

using namespace demian;
using namespace demian::serve;

std::string EnvOrEmpty(const std::string& name) {
  if (name.empty()) return "";
  const char* v = std::getenv(name.c_str());
  return v ? v : "";
}

int RunServe(int argc, char** argv) {
  CLI::App app{"Asynchronous instructor proxy for openpi policy servers: point the robot client at --listen\n"
               "instead of its policy server; requests and replies are relayed unchanged except the prompt."};
  std::string upstream, listen = "127.0.0.1:8001", instructor, endpoint, model, key_env = "OPENAI_API_KEY";
  std::string mode = "async", phases_path, composite = "fix", metrics, store, rewards, image_keys;
  std::string done_key, trigger_key, api_key_env, upstream_key_env, reset_key = "demian/reset", system_prompt;
  double done_threshold = 0.5, instructor_timeout = 10.0;
  bool trigger_any = false;
  int replan_steps = 0, threads = 2, delay_ms = 0;
  uint64_t seed = 0;
  size_t max_frame = 64u << 20;
  app.add_option("--upstream", upstream, "openpi policy server, ws://HOST:PORT")->required();
  app.add_option("--listen", listen, "address to listen on, HOST:PORT (port 0 = any free port)")->capture_default_str();
  app.add_option("--instructor", instructor,
                 "instruction source: embedded | openai | fixed:ASPECT | random | text:TEXT (needed unless --mode off)");
  app.add_option("--instructor-endpoint", endpoint, "openai: base URL of the chat-completions server, e.g. http://127.0.0.1:8002/v1");
  app.add_option("--instructor-model", model, "openai: model name");
  app.add_option("--instructor-api-key-env", key_env, "openai: environment variable holding the API key")->capture_default_str();
  app.add_option("--instructor-system-prompt", system_prompt, "openai: optional system message");
  app.add_option("--instructor-timeout", instructor_timeout, "seconds to wait for an answer (sync waits at most this)")
      ->capture_default_str();
  app.add_option("--instructor-delay-ms", delay_ms, "text: answer latency in milliseconds")->capture_default_str();
  app.add_option("--store", store, "annotation store (embedded, fixed:ASPECT, random)");
  app.add_option("--rewards", rewards, "reward table (embedded)");
  app.add_option("--seed", seed, "seed of the random source")->capture_default_str();
  app.add_option("--image-keys", image_keys, "comma-separated observation keys of the instructor's frames (default: "
                                             "the first three uint8 image arrays)");
  app.add_option("--mode", mode, "async | sync | off")->capture_default_str();
  app.add_option("--phases", phases_path, "JSON file mapping each composite task to its atomic instructions");
  app.add_option("--composite", composite, "fix | dynamic | dynamic-instructor")->capture_default_str();
  app.add_option("--done-key", done_key, "reply key of the policy's done-flag (phase trigger)");
  app.add_option("--done-threshold", done_threshold, "done-flag threshold")->capture_default_str();
  app.add_option("--trigger-key", trigger_key, "observation key of a boolean phase condition");
  app.add_flag("--trigger-any", trigger_any, "with both triggers configured, either one suffices (default: both)");
  app.add_option("--replan-steps", replan_steps, "actions the client executes per request (default: the reply's horizon)");
  app.add_option("--metrics", metrics, "append one JSON line per episode to this file");
  app.add_option("--max-frame-bytes", max_frame, "largest websocket message accepted")->capture_default_str();
  app.add_option("--threads", threads, "network threads")->capture_default_str();
  app.add_option("--api-key-env", api_key_env, "require clients to send the key in this environment variable "
                                               "(header Authorization: Api-Key KEY, or Api-Key: KEY)");
  app.add_option("--upstream-api-key-env", upstream_key_env, "send the key in this environment variable upstream");
  app.add_option("--reset-key", reset_key, "observation key that starts a new episode (removed before forwarding)")
      ->capture_default_str();
  DEMIAN_PARSE(app, argc, argv);

  ProxyOptions po;
  po.upstream = upstream;
  if (auto u = ParseWsUrl(upstream); !u.ok()) return cli::Fail("serve", u.status());
  auto colon = listen.rfind(':');
  if (colon == std::string::npos) return cli::Fail("serve", Status::InvalidArgument("--listen must be HOST:PORT"));
  po.listen_host = listen.substr(0, colon);
  try {
    int port = std::stoi(listen.substr(colon + 1));
    if (port < 0 || port > 65535) throw std::out_of_range("port");
    po.listen_port = static_cast<uint16_t>(port);
  } catch (const std::exception&) {
    return cli::Fail("serve", Status::InvalidArgument("--listen port in '" + listen + "' is not a port number"));
  }
  auto m = ParseInjectionMode(mode);
  if (!m.ok()) return cli::Fail("serve", m.status());
  po.episode.mode = *m;
  auto c = ParseCompositeMode(composite);
  if (!c.ok()) return cli::Fail("serve", c.status());
  po.episode.composite = *c;
  if (!phases_path.empty()) {
    auto table = PhaseTable::Load(phases_path);
    if (!table.ok()) return cli::Fail("serve", table.status());
    po.phases = std::move(table).value();
  } else if (*c != CompositeMode::kFix) {
    return cli::Fail("serve", Status::InvalidArgument("--composite " + composite + " needs --phases FILE"));
  }
  po.episode.trigger.done_key = done_key;
  po.episode.trigger.done_threshold = done_threshold;
  po.episode.trigger.observation_key = trigger_key;
  po.episode.trigger.require_all = !trigger_any;
  if (*c != CompositeMode::kFix && !po.episode.trigger.configured()) {
    return cli::Fail("serve", Status::InvalidArgument("--composite " + composite + " needs --done-key and/or --trigger-key"));
  }
  if (replan_steps < 0) return cli::Fail("serve", Status::InvalidArgument("--replan-steps must be positive"));
  po.episode.replan_steps = replan_steps;
  po.metrics_path = metrics;
  po.max_frame_bytes = max_frame;
  po.threads = threads;
  po.reset_key = reset_key;
  if (instructor_timeout <= 0) return cli::Fail("serve", Status::InvalidArgument("--instructor-timeout must be positive"));
  po.instructor_timeout = std::chrono::milliseconds(static_cast<int64_t>(instructor_timeout * 1000));
  for (size_t start = 0; start < image_keys.size();) {
    size_t comma = image_keys.find(',', start);
    if (comma == std::string::npos) comma = image_keys.size();
    if (comma > start) po.image_keys.push_back(image_keys.substr(start, comma - start));
    start = comma + 1;
  }
  if (po.image_keys.size() > 3) return cli::Fail("serve", Status::InvalidArgument("--image-keys takes at most three keys"));
  if (!api_key_env.empty()) {
    po.api_key = EnvOrEmpty(api_key_env);
    if (po.api_key.empty()) {
      return cli::Fail("serve", Status::InvalidArgument("--api-key-env " + api_key_env + ": the variable is unset or empty"));
    }
  }
  if (!upstream_key_env.empty()) {
    po.upstream_api_key = EnvOrEmpty(upstream_key_env);
    if (po.upstream_api_key.empty()) {
      return cli::Fail("serve", Status::InvalidArgument("--upstream-api-key-env " + upstream_key_env +
                                                        ": the variable is unset or empty"));
    }
  }

  std::unique_ptr<InstructionSource> source;
  if (po.episode.mode != InjectionMode::kOff) {
    if (instructor.empty()) {
      return cli::Fail("serve", Status::InvalidArgument("--instructor is required unless --mode off"));
    }
    InstructionSourceOptions so;
    so.delay = std::chrono::milliseconds(delay_ms);
    so.endpoint = endpoint;
    so.model = model;
    so.api_key = EnvOrEmpty(key_env);
    so.timeout = po.instructor_timeout;
    so.system_prompt = system_prompt;
    so.store_path = store;
    so.rewards_path = rewards;
    so.seed = seed;
    auto made = MakeInstructionSource(instructor, so);
    if (!made.ok()) return cli::Fail("serve", made.status());
    source = std::move(made).value();
    spdlog::info("instructor: {}", source->Describe());
  }

  // Block the signals before any thread starts, so they all inherit the mask and sigwait below
  // is the only receiver.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto proxy = Proxy::Start(po, std::move(source));
  if (!proxy.ok()) return cli::Fail("serve", proxy.status());
  nlohmann::json ready = {{"event", "listening"}, {"host", po.listen_host}, {"port", (*proxy)->port()},
                          {"upstream", upstream}, {"mode", mode}};
  std::printf("%s\n", ready.dump().c_str());
  std::fflush(stdout);
  spdlog::info("listening on {}:{} -> {} (mode {})", po.listen_host, (*proxy)->port(), upstream, mode);

  int sig = 0;
  sigwait(&signals, &sig);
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
