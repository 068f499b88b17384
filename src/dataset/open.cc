// open.cc — format detection: Dataset::Open (dataset.h) dispatches to one reader per on-disk
// format. The readers depend on the Dataset interface only; this file depends on them.
#include <cctype>
#include <filesystem>
#include <system_error>

#include "dataset/dataset.h"
#include "dataset/egoverse.h"
#include "dataset/hdf5.h"
#include "dataset/lerobot.h"
#include "dataset/molmobot.h"

namespace demian::dataset {

namespace fs = std::filesystem;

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
    return Status::InvalidArgument(path + ": --state-key/--action-key choose LeRobot feature columns; this is " + what);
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
