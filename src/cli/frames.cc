// demian frames — write the frames a VLM would see for one episode as lossless PNG files, for
// people checking what sampling picked.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cli/command.h"
#include "common/file.h"
#include "dataset/dataset.h"
#include "video/frames.h"

namespace {

using demian::Result;
using demian::Status;

Result<std::vector<int64_t>> ParseIndices(const std::string& text) {
  std::vector<int64_t> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    size_t used = 0;
    long long v = 0;
    try {
      v = std::stoll(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size()) return Status::InvalidArgument("--index: '" + item + "' is not a frame index");
    out.push_back(v);
  }
  if (out.empty()) return Status::InvalidArgument("--index: no frame index given");
  return out;
}

// "WxH"; either side may be 0 to keep the aspect ratio.
Status ParseSize(const std::string& text, demian::video::SampleOptions& opt) {
  int w = -1, h = -1;
  char x = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') || w < 0 || h < 0 ||
      w > 8192 || h > 8192 || (w == 0 && h == 0))
    return Status::InvalidArgument("--size: '" + text + "' is not WxH (e.g. 224x224; 0 on one side keeps the aspect)");
  opt.width = w;
  opt.height = h;
  return Status::Ok();
}

int RunFrames(int argc, char** argv) {
  CLI::App app{"Write the sampled frames of one episode as PNG files frame_<index>.png\n"
               "(episode-relative index): what a VLM is shown for it.",
               "demian frames"};
  std::string dataset_path, camera, indices_text, size_text, out_dir;
  int64_t episode = -1;
  int count = 10;
  app.add_option("dataset", dataset_path, "Dataset directory (LeRobot) or file (HDF5)")->required();
  app.add_option("--episode", episode, "Episode index")->required();
  app.add_option("--camera", camera, "Camera key (default: the first present camera)");
  auto* count_opt = app.add_option("--count", count, "Frames spread uniformly over the episode (default 10)")
                        ->check(CLI::Range(1, 1000));
  auto* index_opt = app.add_option("--index", indices_text, "Comma-separated episode-relative frame indices");
  count_opt->excludes(index_opt);
  app.add_option("--size", size_text, "Resize to WxH (default: native size)");
  app.add_option("--out", out_dir, "Output directory (created if absent)")->required();
  DEMIAN_PARSE(app, argc, argv);

  demian::video::SampleOptions opt;
  if (!size_text.empty()) {
    Status s = ParseSize(size_text, opt);
    if (!s.ok()) return demian::cli::Fail("frames", s);
  }
  auto ds = demian::dataset::Dataset::Open(dataset_path);
  if (!ds.ok()) return demian::cli::Fail("frames", ds.status());
  const auto& info = (*ds)->info();
  if ((*ds)->Find(episode) < 0)
    return demian::cli::Fail("frames", Status::NotFound(dataset_path + ": no episode " + std::to_string(episode)));
  if (camera.empty()) {
    for (const auto& c : info.cameras)
      if (c.present) {
        camera = c.key;
        break;
      }
    if (camera.empty()) return demian::cli::Fail("frames", Status::NotFound(dataset_path + ": the dataset has no camera with frames"));
  }
  auto src = (*ds)->Video(episode, camera);
  if (!src.ok()) return demian::cli::Fail("frames", src.status());

  std::vector<int64_t> indices;
  if (!indices_text.empty()) {
    auto parsed = ParseIndices(indices_text);
    if (!parsed.ok()) return demian::cli::Fail("frames", parsed.status());
    indices = std::move(*parsed);
  } else {
    indices = demian::video::UniformIndices(0, src->frames, count);
  }
  auto frames = demian::video::SampleFrames(*src, indices, opt);
  if (!frames.ok()) return demian::cli::Fail("frames", frames.status());

  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return demian::cli::Fail("frames", Status::Io(out_dir + ": " + ec.message()));
  for (size_t k = 0; k < indices.size(); ++k) {
    auto png = demian::video::EncodePng((*frames)[k]);
    if (!png.ok()) return demian::cli::Fail("frames", png.status());
    auto path = std::filesystem::path(out_dir) / ("frame_" + std::to_string(indices[k]) + ".png");
    Status s = demian::WriteFileAtomically(path, *png);
    if (!s.ok()) return demian::cli::Fail("frames", s);
    std::printf("%s\n", path.string().c_str());  // one written file per line, for scripts
  }
  std::fprintf(stderr, "demian frames: wrote %zu frames of episode %lld camera %s to %s\n", indices.size(),
               static_cast<long long>(episode), camera.c_str(), out_dir.c_str());
  return 0;
}

}  // namespace

DEMIAN_COMMAND("frames", "write an episode's sampled frames as PNG files", RunFrames);
