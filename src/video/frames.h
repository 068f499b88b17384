// frames.h — the frames a vision-language model sees: uniform sampling of a segment's frame
// range, decoding those frames of one camera of one episode, and encoding them (JPEG for
// requests, PNG for people checking them).
//
// Indices are episode-relative (0 .. VideoSource::frames - 1). Frame i is the frame a user gets
// by decoding the episode's whole stream and taking frame i; for LeRobot v3.0 files holding many
// episodes, the frame presented at from_timestamp + i / fps (reader.h states the exact rule and
// the pixel conversion). Sources whose VideoSource::decode is set (frames stored as arrays or
// per-frame JPEGs) are served through that callback instead of FFmpeg.
//
// Cost: SampleFrames decodes from the keyframe at or before the first wanted frame forward, and
// re-seeks only where that skips decoding; SampleEpisode serves all segments of an episode in
// that one pass, so a corpus costs at most one decode of each frame.
//
// Ownership: results are owned copies. Thread-safety: every function is reentrant; each call
// opens its own decoder, so calls on different threads are independent (the decode callback of
// a VideoSource is called on the caller's thread).
//
// Errors (every message names the file): kInvalidArgument — an index outside [0, frames), a bad
// size or quality; kNotFound — the video file is missing; kCorrupt — the file does not decode or
// ends before a wanted frame; kInternal — a codec library refused.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "dataset/dataset.h"

namespace demian::video {

// `count` indices spread uniformly over [from, to): the centres of `count` equal bins,
// floor(from + (k + 0.5) * (to - from) / count), deduplicated, ascending. Empty when the range
// is empty or count <= 0; fewer than `count` when the range is shorter than count.
std::vector<int64_t> UniformIndices(int64_t from, int64_t to, int count);

struct SampleOptions {
  // Output size; 0,0 = native. One of them 0 keeps the aspect ratio. Resizing uses swscale
  // (area when shrinking, bicubic when enlarging).
  int width = 0;
  int height = 0;
};

// Frames `indices` (episode-relative, any order, duplicates allowed) of one source, in the
// order asked.
Result<std::vector<Image>> SampleFrames(const dataset::VideoSource& src, const std::vector<int64_t>& indices,
                                        const SampleOptions& opt = {});

// Several segments' index lists of ONE episode served in one forward pass; one result list per
// input list, in the same order.
Result<std::vector<std::vector<Image>>> SampleEpisode(const dataset::VideoSource& src,
                                                      const std::vector<std::vector<int64_t>>& per_segment,
                                                      const SampleOptions& opt = {});

// Baseline JPEG (libjpeg-turbo, 4:2:0, quality 1..100).
Result<std::string> EncodeJpeg(const Image& img, int quality = 90);
// Any JPEG libjpeg-turbo reads, to RGB. Pictures over 16384 pixels a side are refused (kCorrupt).
Result<Image> DecodeJpeg(const void* data, size_t size);
// Lossless 8-bit RGB PNG (libpng).
Result<std::string> EncodePng(const Image& img);
// 8-bit RGB/RGBA/gray PNG to RGB (alpha dropped); for tests and tools.
Result<Image> DecodePng(const void* data, size_t size);

}  // namespace demian::video
