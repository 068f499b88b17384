// instructor_factory.h — an InstructionSource from its spec, as `demian serve --instructor SPEC`
// and `demian instruct --backend SPEC` name it. Each built-in source lives in its own file and
// knows nothing of the others or of this factory:
//
//   text:TEXT     text_source.h     constant TEXT after options.delay ("text:" abstains)
//   openai        openai_source.h   a served instructor behind an OpenAI-compatible endpoint
//   embedded      store_source.h    the retrieval instructor over an annotation store
//   fixed:ASPECT  store_source.h    the store's caption of ASPECT for the task
//   random        store_source.h    a random aspect per question, from options.seed
//   learned       learned_source.h  a `demian train-instructor` checkpoint served by a child
//                                   `demian-learn instructor-server`, asked through openai
//
// Thread-safety: both functions may be called from any thread.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "common/status.h"
#include "serve/instructor.h"

namespace demian::serve {

// Builds a source from its spec ("text:...", "openai", "embedded", "fixed:ASPECT", "random",
// "learned"): a registered factory for the spec's name first, then the built-in sources.
// Errors: InvalidArgument for an unknown spec or missing options (e.g. openai without an
// endpoint); the chosen source's own errors (see its header).
Result<std::unique_ptr<InstructionSource>> MakeInstructionSource(const std::string& spec,
                                                                 const InstructionSourceOptions& options);

// EXTENSION POINT: a factory for spec prefix `name` ("embedded", "fixed", "random"); the spec's
// text after "name:" (or "") is passed as `arg`. A registered factory takes precedence over the
// built-in ones. Call it explicitly (e.g. from src/cli/serve.cc) rather than from a static
// initializer, which a static library may drop. A null factory unregisters. Thread-safe.
using InstructionSourceFactory = std::function<Result<std::unique_ptr<InstructionSource>>(
    const std::string& arg, const InstructionSourceOptions& options)>;
void RegisterInstructionSourceFactory(const std::string& name, InstructionSourceFactory factory);

}  // namespace demian::serve
