// setup.h — from the settings of `demian serve` (its command line, as values) to a validated
// ProxyOptions and instruction source, so the CLI only parses flags and the checks are testable.
//
// Secrets: the API keys are read from the environment variables the settings name (never from
// the command line itself) and go only into ProxyOptions / InstructionSourceOptions.
// Thread-safety: free functions; PrepareServe reads the process environment.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>

#include "common/status.h"
#include "serve/instructor.h"
#include "serve/proxy.h"

namespace demian::serve {

// The command line of `demian serve`, defaults as documented in its --help.
struct ServeSettings {
  std::string upstream;                        // ws://HOST:PORT (required)
  std::string listen = "127.0.0.1:8001";       // HOST:PORT, port 0 = any free port
  std::string instructor;                      // source spec (required unless mode off)
  std::string endpoint, model, system_prompt;  // openai source
  std::string key_env = "OPENAI_API_KEY";      // openai source: variable holding the key (may be unset)
  double instructor_timeout_s = 10.0;
  int instructor_attempts = 1;  // openai source: HTTP requests per question
  int delay_ms = 0;            // text source
  std::string store, rewards;  // store-backed sources
  std::string checkpoint;      // learned source
  uint64_t seed = 0;
  std::string image_keys;  // comma-separated, at most three
  std::string mode = "async";
  std::string phases_path;
  std::string composite = "fix";
  std::string done_key, trigger_key;
  double done_threshold = 0.5;
  bool trigger_any = false;
  int replan_steps = 0;
  std::string metrics;
  size_t max_frame_bytes = 64u << 20;
  int threads = 2;
  std::string api_key_env;       // clients must send this variable's value
  std::string upstream_key_env;  // sent upstream
  std::string reset_key = "demian/reset";
};

struct ServeSetup {
  ProxyOptions proxy;
  std::unique_ptr<InstructionSource> source;  // null when the mode is off
};

// "HOST:PORT" -> (host, port). Errors: kInvalidArgument without a ':' or with a port that is not
// a number in 0..65535.
Result<std::pair<std::string, uint16_t>> ParseListenAddress(const std::string& listen);

// Validates `settings` and builds what Proxy::Start takes. Errors: kInvalidArgument naming the
// flag (--listen, --composite without --phases or a trigger, --replan-steps, --instructor-timeout,
// --instructor-attempts, --image-keys, an --api-key-env / --upstream-api-key-env whose variable is unset or empty,
// --instructor missing); the phase table's and MakeInstructionSource's own errors (instructor_factory.h).
Result<ServeSetup> PrepareServe(const ServeSettings& settings);

}  // namespace demian::serve
