// command.h — the registry of `demian` subcommands.
//
// Each file in src/cli/ defines one subcommand: it parses its flags (CLI11), calls the core
// library, and maps a Status to an exit code and a one-line message. It registers itself with
// DEMIAN_COMMAND, so adding a command touches no shared file.
//
// Exit codes: 0 success, 1 runtime failure, 2 usage error.
//
// Ownership and threads: the registry is a process-wide vector filled by static initialisers
// before main() and only read afterwards (main.cc); commands run one at a time on the main
// thread.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace demian::cli {

// argv[0] is the subcommand name ("inspect"), as CLI11 expects a program name there.
using CommandFn = int (*)(int argc, char** argv);

struct Command {
  std::string name;
  std::string summary;
  CommandFn run;
};

std::vector<Command>& Commands();

struct Registrar {
  Registrar(const char* name, const char* summary, CommandFn fn) { Commands().push_back({name, summary, fn}); }
};

// Prints "demian <command>: <status message>" to stderr and returns the exit code for it.
int Fail(const std::string& command, const Status& status);

// For commands that serve until interrupted. BlockTerminationSignals blocks SIGINT and SIGTERM in
// the calling thread; call it before any thread starts, so every thread inherits the mask and
// WaitForTerminationSignal (which returns the signal that came) is their only receiver.
void BlockTerminationSignals();
int WaitForTerminationSignal();

}  // namespace demian::cli

#define DEMIAN_COMMAND(name, summary, fn) \
  static ::demian::cli::Registrar demian_registrar_##fn(name, summary, fn)

// Parses with CLI11 inside a command function; returns 0 for --help, 2 for a usage error.
#define DEMIAN_PARSE(app, argc, argv)          \
  try {                                        \
    (app).parse((argc), (argv));               \
  } catch (const CLI::ParseError& e) {         \
    int rc_ = (app).exit(e);                   \
    return rc_ == 0 ? 0 : 2;                   \
  }
