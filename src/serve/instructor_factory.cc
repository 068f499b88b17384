#include "serve/instructor_factory.h"

#include <map>
#include <mutex>

#include "serve/learned_source.h"
#include "serve/openai_source.h"
#include "serve/store_source.h"
#include "serve/text_source.h"

namespace demian::serve {

namespace {

std::mutex& RegistryMutex() {
  static std::mutex mu;
  return mu;
}
std::map<std::string, InstructionSourceFactory>& Registry() {
  static std::map<std::string, InstructionSourceFactory> registry;
  return registry;
}

}  // namespace

void RegisterInstructionSourceFactory(const std::string& name, InstructionSourceFactory factory) {
  std::lock_guard lock(RegistryMutex());
  if (factory) {
    Registry()[name] = std::move(factory);
  } else {
    Registry().erase(name);
  }
}

Result<std::unique_ptr<InstructionSource>> MakeInstructionSource(const std::string& spec,
                                                                 const InstructionSourceOptions& options) {
  const auto colon = spec.find(':');
  const std::string name = spec.substr(0, colon);
  const std::string arg = colon == std::string::npos ? "" : spec.substr(colon + 1);
  {
    std::lock_guard lock(RegistryMutex());
    auto it = Registry().find(name);
    if (it != Registry().end()) return it->second(arg, options);
  }
  if (name == "text") return MakeTextSource(arg, options.delay);
  if (name == "openai") return MakeOpenAiSource(options);
  if (name == "embedded" || name == "fixed" || name == "random") return MakeStoreSource(name, arg, options);
  if (name == "learned") return MakeLearnedSource(options);
  return Status::InvalidArgument("unknown instructor '" + spec +
                                 "': expected embedded, learned, openai, fixed:ASPECT, random or text:TEXT");
}

}  // namespace demian::serve
