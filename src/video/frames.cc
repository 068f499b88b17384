// frames.cc — sampling on top of VideoReader; see frames.h.
#include "video/frames.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "video/reader.h"

namespace demian::video {

std::vector<int64_t> UniformIndices(int64_t from, int64_t to, int count) {
  std::vector<int64_t> out;
  if (to <= from || count <= 0) return out;
  const __int128 length = static_cast<__int128>(to) - from;
  out.reserve(static_cast<size_t>(std::min<__int128>(count, length)));
  for (int k = 0; k < count; ++k) {
    // Centre of bin k, in integer arithmetic so large ranges do not lose precision.
    int64_t i = from + static_cast<int64_t>((2 * static_cast<__int128>(k) + 1) * length / (2 * static_cast<__int128>(count)));
    if (out.empty() || out.back() != i) out.push_back(i);
  }
  return out;
}

namespace {

std::string SourceName(const dataset::VideoSource& src) {
  return src.path.empty() ? "camera " + src.camera : src.path;
}

Status CheckIndices(const dataset::VideoSource& src, const std::vector<int64_t>& indices) {
  for (int64_t i : indices) {
    if (i < 0 || (src.frames > 0 && i >= src.frames))
      return Status::InvalidArgument(SourceName(src) + ": frame index " + std::to_string(i) +
                                     " out of range [0, " + std::to_string(src.frames) + ")");
  }
  return Status::Ok();
}

// Resizes an RGB image given by a decode callback (arrays, per-frame JPEGs) the way the reader
// would: area average when shrinking, bilinear when enlarging. Done here without swscale so the
// callback path has no FFmpeg state.
Image Resize(const Image& in, int width, int height) {
  if (width == 0 && height == 0) return in;
  if (width == 0) width = std::max(2, static_cast<int>(static_cast<int64_t>(in.width) * height / std::max(1, in.height)) / 2 * 2);
  if (height == 0) height = std::max(2, static_cast<int>(static_cast<int64_t>(in.height) * width / std::max(1, in.width)) / 2 * 2);
  if (width == in.width && height == in.height) return in;
  Image out;
  out.width = width;
  out.height = height;
  out.rgb.resize(static_cast<size_t>(width) * height * 3);
  const double sx = static_cast<double>(in.width) / width, sy = static_cast<double>(in.height) / height;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      // The source rectangle of this output pixel (at least one source pixel wide).
      double x0 = x * sx, x1 = std::max(x0 + 1, (x + 1) * sx), y0 = y * sy, y1 = std::max(y0 + 1, (y + 1) * sy);
      double acc[3] = {0, 0, 0}, wsum = 0;
      for (int yy = static_cast<int>(y0); yy < std::min<int>(in.height, static_cast<int>(std::ceil(y1))); ++yy) {
        double wy = std::min<double>(yy + 1, y1) - std::max<double>(yy, y0);
        for (int xx = static_cast<int>(x0); xx < std::min<int>(in.width, static_cast<int>(std::ceil(x1))); ++xx) {
          double w = wy * (std::min<double>(xx + 1, x1) - std::max<double>(xx, x0));
          const uint8_t* p = in.pixel(xx, yy);
          for (int c = 0; c < 3; ++c) acc[c] += w * p[c];
          wsum += w;
        }
      }
      uint8_t* q = out.rgb.data() + (static_cast<size_t>(y) * width + x) * 3;
      for (int c = 0; c < 3; ++c) q[c] = static_cast<uint8_t>(std::clamp(std::lround(acc[c] / std::max(wsum, 1e-9)), 0L, 255L));
    }
  }
  return out;
}

Result<std::vector<Image>> FromCallback(const dataset::VideoSource& src, const std::vector<int64_t>& indices,
                                        const SampleOptions& opt) {
  std::map<int64_t, Image> cache;  // duplicates decode once
  std::vector<Image> out;
  out.reserve(indices.size());
  for (int64_t i : indices) {
    auto it = cache.find(i);
    if (it == cache.end()) {
      auto img = src.decode(i);
      if (!img.ok()) return img.status().WithContext(SourceName(src) + ": frame " + std::to_string(i));
      if (img->width <= 0 || img->height <= 0 ||
          img->rgb.size() != static_cast<size_t>(img->width) * img->height * 3)
        return Status::Corrupt(SourceName(src) + ": frame " + std::to_string(i) + " has a malformed image");
      it = cache.emplace(i, Resize(*img, opt.width, opt.height)).first;
    }
    out.push_back(it->second);
  }
  return out;
}

}  // namespace

Result<std::vector<Image>> SampleFrames(const dataset::VideoSource& src, const std::vector<int64_t>& indices,
                                        const SampleOptions& opt) {
  DEMIAN_RETURN_IF_ERROR(CheckIndices(src, indices));
  if (opt.width < 0 || opt.height < 0 || opt.width > 16384 || opt.height > 16384)
    return Status::InvalidArgument(SourceName(src) + ": bad output size " + std::to_string(opt.width) + "x" +
                                   std::to_string(opt.height));
  if (indices.empty()) return std::vector<Image>{};
  if (src.decode) return FromCallback(src, indices, opt);
  if (src.path.empty()) return Status::NotFound("camera " + src.camera + ": the source has neither a file nor a decoder");
  ReaderOptions ro;
  ro.fps = src.fps;
  ro.offset_seconds = src.from_timestamp;
  ro.width = opt.width;
  ro.height = opt.height;
  DEMIAN_ASSIGN_OR_RETURN(auto reader, VideoReader::Open(src.path, ro));
  return reader->Frames(indices);
}

Result<std::vector<std::vector<Image>>> SampleEpisode(const dataset::VideoSource& src,
                                                      const std::vector<std::vector<int64_t>>& per_segment,
                                                      const SampleOptions& opt) {
  std::vector<int64_t> all;
  for (const auto& list : per_segment) all.insert(all.end(), list.begin(), list.end());
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  DEMIAN_ASSIGN_OR_RETURN(std::vector<Image> frames, SampleFrames(src, all, opt));
  std::vector<std::vector<Image>> out(per_segment.size());
  for (size_t s = 0; s < per_segment.size(); ++s) {
    out[s].reserve(per_segment[s].size());
    for (int64_t i : per_segment[s]) {
      size_t k = static_cast<size_t>(std::lower_bound(all.begin(), all.end(), i) - all.begin());
      out[s].push_back(frames[k]);
    }
  }
  return out;
}

}  // namespace demian::video
