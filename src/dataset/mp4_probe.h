// mp4_probe.h — the codec and frame size of an mp4's first video track, read from the ISO BMFF
// boxes (moov/trak/tkhd for the size, mdia/hdlr for the track kind, mdia/minf/stbl/stsd for the
// sample entry), without FFmpeg: the dataset layer fills Camera::codec/width/height with it
// for formats whose metadata does not record them (MolmoBot).
//
// Codec names follow ffprobe: avc1/avc3 -> "h264", hvc1/hev1 -> "hevc", av01 -> "av1",
// vp09 -> "vp9", mp4v -> "mpeg4"; another sample entry gives its four characters.
//
// Bounds on untrusted files: the moov box is read whole only up to 64 MiB; nesting is followed
// to the depth the path above needs. Thread-safety: pure functions.
// Errors: kNotFound (no such file), kCorrupt (not an mp4, no moov, no video track, truncated
// boxes), each naming the file.
#pragma once

#include <string>
#include <string_view>

#include "common/status.h"

namespace demian::dataset {

struct Mp4VideoInfo {
  std::string codec;
  int width = 0;
  int height = 0;
};

// Probes the file at `path`.
Result<Mp4VideoInfo> ProbeMp4(const std::string& path);

// Parses the payload of a moov box (the bytes after its 8- or 16-byte header).
Result<Mp4VideoInfo> ParseMoov(std::string_view moov);

}  // namespace demian::dataset
