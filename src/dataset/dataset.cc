// dataset.cc — format detection: Dataset::Open dispatches to one reader per on-disk format.
#include "dataset/dataset.h"

#include <cctype>
#include <filesystem>
#include <system_error>

#include "dataset/egoverse.h"
#include "dataset/hdf5.h"
#include "dataset/lerobot.h"
#include "dataset/molmobot.h"

namespace demian::dataset {

namespace fs = std::filesystem;

const char* FormatName(Format f) {
  switch (f) {
    case Format::kLeRobot: return "lerobot";
    case Format::kHdf5: return "hdf5";
    case Format::kMolmoBot: return "molmobot";
    case Format::kEgoVerse: return "egoverse";
  }
  return "unknown";
}

Result<size_t> Dataset::Position(int64_t episode_index) const {
  int64_t at = Find(episode_index);
  if (at < 0)
    return Status::NotFound(info().root + ": no episode " + std::to_string(episode_index) + " (the dataset has " +
                            std::to_string(episodes().size()) + ")");
  return static_cast<size_t>(at);
}

int64_t Dataset::Find(int64_t episode_index) const {
  const auto& eps = episodes();
  // Episodes are sorted by index; most datasets number them 0..n-1, so try the direct slot.
  if (episode_index >= 0 && episode_index < static_cast<int64_t>(eps.size()) &&
      eps[static_cast<size_t>(episode_index)].index == episode_index)
    return episode_index;
  size_t lo = 0, hi = eps.size();
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (eps[mid].index < episode_index) lo = mid + 1;
    else hi = mid;
  }
  if (lo < eps.size() && eps[lo].index == episode_index) return static_cast<int64_t>(lo);
  return -1;
}

namespace {

bool HasExtension(const fs::path& p, std::initializer_list<const char*> exts) {
  std::string ext = p.extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* e : exts)
    if (ext == e) return true;
  return false;
}

}  // namespace

Result<std::unique_ptr<Dataset>> Dataset::Open(const std::string& path) { return Open(path, OpenOptions{}); }

Result<std::unique_ptr<Dataset>> Dataset::Open(const std::string& path, const OpenOptions& options) {
  const bool keys = !options.state_key.empty() || !options.action_key.empty();
  auto no_keys = [&](const std::string& what) {
    return Status::InvalidArgument(path + ": --state-key/--action-key choose LeRobot feature columns; this is " +
                                   what);
  };
  std::error_code ec;
  fs::path p = fs::absolute(fs::path(path), ec);
  if (ec) p = fs::path(path);
  fs::file_status st = fs::status(p, ec);
  if (ec || !fs::exists(st)) return Status::NotFound(p.string() + ": no such file or directory");

  // --- HDF5 (robomimic / RoboCasa, MolmoBot): a regular file ending .h5 / .hdf5 -------------
  // A file whose root holds traj_<i> groups is MolmoBot's; anything else robomimic's.
  if (fs::is_regular_file(st) && HasExtension(p, {".h5", ".hdf5"})) {
    if (keys) return no_keys("an HDF5 file");
    if (IsMolmoBotFile(p.string())) return OpenMolmoBot(p.string());
    return OpenHdf5(p.string());
  }

  // --- LeRobot v2.x / v3.0: a directory with meta/info.json ----------------------------------
  if (fs::is_directory(st)) {
    if (fs::exists(p / "meta" / "info.json", ec)) return OpenLeRobot(p.string(), options);
    if (keys) return no_keys("not a LeRobot dataset");
    // --- MolmoBot: a directory of traj*.h5 files (house_<h>/trajectories_batch_k_of_n.h5) --
    if (IsMolmoBotDirectory(p.string())) return OpenMolmoBot(p.string());
    // A directory that looks like a LeRobot dataset with its info.json gone is a broken
    // dataset (runtime failure), not a usage error.
    if (fs::is_directory(p / "meta", ec) || fs::is_directory(p / "data", ec))
      return Status::NotFound((p / "meta" / "info.json").string() +
                              ": missing (a LeRobot dataset needs meta/info.json)");
    // --- EgoVerse: Zarr v3 episode groups (a directory with zarr.json, or of such) -----------
    if (LooksLikeEgoVerse(p.string())) return OpenEgoVerse(p.string());
  }
  return Status::InvalidArgument(p.string() +
                                 ": not a dataset of any known format (expected a LeRobot "
                                 "directory with meta/info.json)");
}

}  // namespace demian::dataset
