// `demian train`, `demian policy`, `demian train-instructor`, `demian instructor-server` and
// `demian evaluate-instructor`: run by the demian-learn binary beside this one.
//
// They are the only commands that need LibTorch, whose ~280 shared libraries take about a second
// to load; keeping them in their own binary keeps every other command's start-up short. The
// commands here exec demian-learn with the same arguments, so users and scripts see one tool.
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "cli/command.h"
#include "common/paths.h"

namespace demian::cli {
namespace {

int ExecLearn(int argc, char** argv) {
  std::string bin = LearnBinary();  // common/paths.h
  std::vector<char*> args;
  args.push_back(const_cast<char*>("demian"));
  for (int i = 0; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  // LibTorch's OpenMP pool must wait passively on shared cores (learn/runtime.h); libgomp reads
  // the variable when it loads, so set it before the exec rather than re-executing there.
  setenv("OMP_WAIT_POLICY", "PASSIVE", /*overwrite=*/0);
  execv(bin.c_str(), args.data());
  std::fprintf(stderr, "demian %s: cannot run %s: %s (build it with `cmake --build <build dir> --target demian-learn`)\n",
               argv[0], bin.c_str(), std::strerror(errno));
  return 1;
}

}  // namespace

DEMIAN_COMMAND("train", "train the miniature DeMiAn VLA (LibTorch) on a LeRobot dataset", ExecLearn);

// A second registration of the same function needs a distinct registrar name.
static Registrar demian_registrar_policy("policy", "serve a trained policy checkpoint over the openpi websocket protocol",
                                         ExecLearn);
static Registrar demian_registrar_train_instructor("train-instructor",
                                                   "train the learned instructor (LibTorch) on demian sft's data", ExecLearn);
static Registrar demian_registrar_instructor_server(
    "instructor-server", "serve a learned-instructor checkpoint over OpenAI chat-completions", ExecLearn);
static Registrar demian_registrar_evaluate_instructor(
    "evaluate-instructor", "offline figures of a learned instructor on held-out SFT episodes", ExecLearn);

}  // namespace demian::cli
