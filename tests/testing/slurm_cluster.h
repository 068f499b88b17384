// slurm_cluster.h — a real single-node Slurm cluster of a test's own, inside a temporary
// directory: munged with a fresh key, slurmctld and slurmd with a generated slurm.conf
// (proctrack/linuxproc, no cgroups, one partition whose node is this host, non-default ports,
// every state/spool/pid/log path inside the directory).
//
// Needs root (SlurmUser=root) and the Debian packages munge and slurm-wlm; Unavailable() says
// in one line why a test must skip. The daemons run in the foreground as children of the test
// process. Shutdown() (also run by the destructor, so a failing test cleans up too) cancels every
// job, stops slurmctld/slurmd (`scontrol shutdown`, then SIGKILL after a timeout) and munged, and
// finally kills by pid any process left whose environment carries this cluster's marker
// (DEMIAN_SLURM_TEST_DIR=<dir>, set for the daemons and every command run through Env(), so
// slurmstepd and the job's own processes carry it too). LeftoverPids() lets a test assert that
// nothing was left behind.
//
// Thread-safety: one thread at a time.
#pragma once

#include <string>
#include <vector>

#include "testing/testing.h"

namespace demian::testing {

class SlurmCluster {
 public:
  // "" when a cluster can be started here; otherwise why not (not root, a binary missing).
  static std::string Unavailable();

  // `dir` must exist and outlive the cluster.
  explicit SlurmCluster(std::string dir);
  ~SlurmCluster();
  SlurmCluster(const SlurmCluster&) = delete;
  SlurmCluster& operator=(const SlurmCluster&) = delete;

  // Writes the configuration, starts the daemons and waits (up to `timeout_s`) until the node
  // is idle. On failure returns false with `error()` holding what went wrong and the logs' tails.
  bool Start(double timeout_s = 30);
  const std::string& error() const { return error_; }

  // argv prefixed with `env SLURM_CONF=... DEMIAN_SLURM_TEST_DIR=... <extra_env>`, for Run() or
  // Background.
  std::vector<std::string> Env(const std::vector<std::string>& argv,
                               const std::vector<std::string>& extra_env = {}) const;
  RunResult Run(const std::vector<std::string>& argv, const std::vector<std::string>& extra_env = {}) const;

  // State of one job or array task per squeue ("RUNNING", "PENDING", ...; "" when gone).
  std::string JobState(const std::string& job_id) const;

  // Stops everything (idempotent). Returns false if something had to be killed by force.
  bool Shutdown();
  // Processes still alive that carry this cluster's marker.
  std::vector<int> LeftoverPids() const;

  const std::string& dir() const { return dir_; }
  const std::string& conf() const { return conf_; }
  // The tail of every log file in the cluster directory (for failure messages).
  std::string LogTails() const;

 private:
  int Spawn(const std::vector<std::string>& argv, const std::string& log) const;
  std::string dir_, conf_, marker_;
  int munged_ = -1, slurmctld_ = -1, slurmd_ = -1;
  std::string error_;
  bool started_ = false;
};

}  // namespace demian::testing
