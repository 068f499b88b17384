// sample_fixture.cc — testing::SampleDataset (testing.h): one generated sample dataset per
// build and option set, shared by every test process.
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "testing/testing.h"

namespace demian::testing {

namespace fs = std::filesystem;

namespace {

uint64_t Fnv1a(uint64_t h, const std::string& s) {
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  h ^= 0xff;  // field separator
  h *= 1099511628211ull;
  return h;
}

fs::path TestTmpRoot() {
  const char* v = std::getenv("DEMIAN_TEST_TMP");
  return v ? fs::path(v) : fs::path(DEMIAN_TEST_BUILD_DIR) / "test-tmp";
}

// Every regular file below `dir` becomes read-only, so a test that writes into the shared
// dataset fails loudly instead of changing what the others read.
void MakeFilesReadOnly(const fs::path& dir) {
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (it->is_regular_file(ec)) fs::permissions(it->path(), fs::perms::owner_read | fs::perms::group_read |
                                                                 fs::perms::others_read, ec);
  }
}

}  // namespace

std::string SampleDataset(const std::vector<std::string>& options, const std::string& name, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return std::string();
  };
  // The key: the options, the name, and the binary that generates (a rebuilt binary may
  // generate different data, e.g. a new sample task).
  uint64_t key = 14695981039346656037ull;
  key = Fnv1a(key, name);
  for (const auto& o : options) key = Fnv1a(key, o);
  struct stat bin {};
  if (::stat(DemianBin().c_str(), &bin) != 0) return fail("cannot stat " + DemianBin());
  key = Fnv1a(key, std::to_string(bin.st_size));
  key = Fnv1a(key, std::to_string(bin.st_mtim.tv_sec) + "." + std::to_string(bin.st_mtim.tv_nsec));
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(key));

  const fs::path fixtures = TestTmpRoot() / "fixtures";
  const fs::path final_dir = fixtures / ("sample-" + std::string(hex));
  const fs::path dataset = final_dir / name;
  std::error_code ec;
  if (fs::is_directory(dataset, ec)) return dataset.string();  // generated earlier (renamed in whole)

  fs::create_directories(fixtures, ec);
  if (ec) return fail("cannot create " + fixtures.string() + ": " + ec.message());
  const fs::path lock_path = fixtures / ("sample-" + std::string(hex) + ".lock");
  int fd = ::open(lock_path.c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644);
  if (fd < 0) return fail("cannot open " + lock_path.string());
  // Blocks while another process generates the same dataset; it is then there to reuse.
  if (::flock(fd, LOCK_EX) != 0) {
    ::close(fd);
    return fail("cannot lock " + lock_path.string());
  }
  std::string result;
  if (fs::is_directory(dataset, ec)) {
    result = dataset.string();
  } else {
    const fs::path tmp = fixtures / ("sample-" + std::string(hex) + ".tmp." + std::to_string(::getpid()));
    fs::remove_all(tmp, ec);
    fs::create_directories(tmp, ec);
    std::vector<std::string> args{"sample", "--out", (tmp / name).string()};
    args.insert(args.end(), options.begin(), options.end());
    RunResult r = RunDemian(args);
    if (r.exit_code != 0) {
      fs::remove_all(tmp, ec);
      if (error) *error = "demian sample failed (exit " + std::to_string(r.exit_code) + "): " + r.err;
    } else {
      MakeFilesReadOnly(tmp);
      fs::rename(tmp, final_dir, ec);  // atomic: readers see all of it or nothing
      if (ec) {
        if (error) *error = "cannot rename " + tmp.string() + " to " + final_dir.string() + ": " + ec.message();
      } else {
        result = dataset.string();
      }
    }
  }
  ::flock(fd, LOCK_UN);
  ::close(fd);
  return result;
}

const std::string& MixedSampleDataset() {
  static std::unique_ptr<TempDir> dir;
  static std::string path;
  if (!dir) {
    dir = std::make_unique<TempDir>("mixed");
    std::string error;
    const std::string sample = SampleDataset({"--episodes", "3", "--size", "32x32"}, "ds", &error);
    EXPECT_FALSE(sample.empty()) << error;
    const std::string store = *dir / "ann.duckdb", mixed = *dir / "mixed";
    auto r = RunDemian({"annotate", sample, "--store", store, "--backend", "kinematic", "--strategy", "gripper"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    r = RunDemian({"mix", "--store", store, "--out", mixed, "--seed", "1"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    path = mixed;
  }
  return path;
}

}  // namespace demian::testing
