// robot_client: a simulated robot loop speaking openpi's client protocol. At --rate-hz it executes
// one action per step and requests a new chunk every --replan-steps steps, sending three 224x224x3
// uint8 images, an 8-dim state and --prompt; prints a JSON report (step timing, request round
// trips, the prompts the server echoed) on stdout.
#include <cstdio>
#include <cstdlib>

#include <CLI/CLI.hpp>

#include "common/log.h"
#include "serve/openpi_client.h"

int main(int argc, char** argv) {
  demian::serve::RobotLoopOptions o;
  CLI::App app{"Simulated openpi robot client."};
  std::string api_key_env;
  app.add_option("--url", o.url, "policy server or proxy, ws://HOST:PORT")->required();
  app.add_option("--rate-hz", o.rate_hz, "control rate")->capture_default_str();
  app.add_option("--replan-steps", o.replan_steps, "actions executed per chunk")->capture_default_str();
  app.add_option("--steps", o.steps, "control steps to run")->capture_default_str();
  app.add_option("--prompt", o.prompt, "task prompt")->capture_default_str();
  app.add_option("--cameras", o.cameras, "images per observation")->capture_default_str();
  app.add_option("--image-size", o.image_size, "image side in pixels")->capture_default_str();
  app.add_option("--state-dim", o.state_dim, "state dimension")->capture_default_str();
  app.add_option("--trigger-key", o.trigger_key, "boolean observation key, true on --trigger-requests");
  app.add_option("--trigger-requests", o.trigger_requests, "0-based request indices where the trigger key is true");
  app.add_option("--reset-requests", o.reset_requests, "requests that carry demian/reset: true");
  app.add_option("--api-key-env", api_key_env, "send the key in this environment variable (Authorization: Api-Key)");
  CLI11_PARSE(app, argc, argv);
  demian::InitLogging();
  if (!api_key_env.empty()) {
    const char* v = std::getenv(api_key_env.c_str());
    o.api_key = v ? v : "";
  }
  auto report = demian::serve::RunRobotLoop(o);
  if (!report.ok()) {
    std::fprintf(stderr, "robot_client: %s\n", report.status().ToString().c_str());
    return 1;
  }
  std::printf("%s\n", report->ToJson().dump().c_str());
  return 0;
}
