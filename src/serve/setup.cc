#include "serve/setup.h"

#include <cstdlib>
#include <stdexcept>

#include "serve/instructor_factory.h"

namespace demian::serve {

namespace {

std::string EnvOrEmpty(const std::string& name) {
  if (name.empty()) return "";
  const char* v = std::getenv(name.c_str());
  return v ? v : "";
}

std::vector<std::string> SplitKeys(const std::string& keys) {
  std::vector<std::string> out;
  for (size_t start = 0; start < keys.size();) {
    size_t comma = keys.find(',', start);
    if (comma == std::string::npos) comma = keys.size();
    if (comma > start) out.push_back(keys.substr(start, comma - start));
    start = comma + 1;
  }
  return out;
}

}  // namespace

Result<std::pair<std::string, uint16_t>> ParseListenAddress(const std::string& listen) {
  auto colon = listen.rfind(':');
  if (colon == std::string::npos) return Status::InvalidArgument("--listen must be HOST:PORT");
  try {
    int port = std::stoi(listen.substr(colon + 1));
    if (port < 0 || port > 65535) throw std::out_of_range("port");
    return std::make_pair(listen.substr(0, colon), static_cast<uint16_t>(port));
  } catch (const std::exception&) {
    return Status::InvalidArgument("--listen port in '" + listen + "' is not a port number");
  }
}

Result<ServeSetup> PrepareServe(const ServeSettings& s) {
  ServeSetup setup;
  ProxyOptions& po = setup.proxy;
  po.upstream = s.upstream;
  DEMIAN_RETURN_IF_ERROR(ParseWsUrl(s.upstream).status());
  DEMIAN_ASSIGN_OR_RETURN(auto listen, ParseListenAddress(s.listen));
  po.listen_host = listen.first;
  po.listen_port = listen.second;
  DEMIAN_ASSIGN_OR_RETURN(po.episode.mode, ParseInjectionMode(s.mode));
  DEMIAN_ASSIGN_OR_RETURN(po.episode.composite, ParseCompositeMode(s.composite));
  const bool composite = po.episode.composite != CompositeMode::kFix;
  if (!s.phases_path.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(po.phases, PhaseTable::Load(s.phases_path));
  } else if (composite) {
    return Status::InvalidArgument("--composite " + s.composite + " needs --phases FILE");
  }
  po.episode.trigger.done_key = s.done_key;
  po.episode.trigger.done_threshold = s.done_threshold;
  po.episode.trigger.observation_key = s.trigger_key;
  po.episode.trigger.require_all = !s.trigger_any;
  if (composite && !po.episode.trigger.configured())
    return Status::InvalidArgument("--composite " + s.composite + " needs --done-key and/or --trigger-key");
  if (s.replan_steps < 0) return Status::InvalidArgument("--replan-steps must be positive");
  po.episode.replan_steps = s.replan_steps;
  po.metrics_path = s.metrics;
  po.max_frame_bytes = s.max_frame_bytes;
  po.threads = s.threads;
  po.reset_key = s.reset_key;
  if (s.instructor_timeout_s <= 0) return Status::InvalidArgument("--instructor-timeout must be positive");
  po.instructor_timeout = std::chrono::milliseconds(static_cast<int64_t>(s.instructor_timeout_s * 1000));
  po.image_keys = SplitKeys(s.image_keys);
  if (po.image_keys.size() > 3) return Status::InvalidArgument("--image-keys takes at most three keys");
  if (!s.api_key_env.empty()) {
    po.api_key = EnvOrEmpty(s.api_key_env);
    if (po.api_key.empty())
      return Status::InvalidArgument("--api-key-env " + s.api_key_env + ": the variable is unset or empty");
  }
  if (!s.upstream_key_env.empty()) {
    po.upstream_api_key = EnvOrEmpty(s.upstream_key_env);
    if (po.upstream_api_key.empty())
      return Status::InvalidArgument("--upstream-api-key-env " + s.upstream_key_env +
                                     ": the variable is unset or empty");
  }

  if (po.episode.mode == InjectionMode::kOff) return setup;
  if (s.instructor.empty()) return Status::InvalidArgument("--instructor is required unless --mode off");
  InstructionSourceOptions so;
  so.delay = std::chrono::milliseconds(s.delay_ms);
  so.endpoint = s.endpoint;
  so.model = s.model;
  so.api_key = EnvOrEmpty(s.key_env);
  so.timeout = po.instructor_timeout;
  if (s.instructor_attempts < 1) return Status::InvalidArgument("--instructor-attempts must be at least 1");
  so.max_attempts = s.instructor_attempts;
  so.system_prompt = s.system_prompt;
  so.store_path = s.store;
  so.rewards_path = s.rewards;
  so.seed = s.seed;
  so.checkpoint = s.checkpoint;
  DEMIAN_ASSIGN_OR_RETURN(setup.source, MakeInstructionSource(s.instructor, so));
  return setup;
}

}  // namespace demian::serve
