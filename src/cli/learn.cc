// `demian train` and `demian policy`: run by the demian-learn binary beside this one.
//
// They are the only commands that need LibTorch, whose ~280 shared libraries take about a second
// to load; keeping them in their own binary keeps every other command's start-up short. The
// commands here exec demian-learn with the same arguments, so users and scripts see one tool.
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "cli/command.h"

namespace demian::cli {
namespace {

// demian-learn in the directory of the running binary.
std::string LearnBinary() {
  std::error_code ec;
  auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return "demian-learn";
  return (self.parent_path() / "demian-learn").string();
}

int ExecLearn(int argc, char** argv) {
  std::string bin = LearnBinary();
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

}  // namespace demian::cli
