// reader.h — random access to the frames of one video file, decoded with FFmpeg to RGB.
//
// A VideoReader opens a file once (libavformat demuxer + libavcodec decoder + libswscale
// converter) and hands out frames by index. Frame i is the frame presented at
//
//     t(i) = start + offset + i / fps      (seconds; `start` = the stream's start_time)
//
// i.e. for a per-episode file (offset 0) the i-th frame a user gets by decoding the whole stream,
// and for a LeRobot v3.0 file holding many episodes (offset = the episode's from_timestamp) the
// episode's i-th frame. Of the decoded frames the one whose presentation timestamp is nearest
// t(i) is returned (ties go to the earlier one), so rounding in from_timestamp or a time base
// that does not divide 1/fps exactly does not shift a frame.
//
// Access pattern: a request for several frames is served in ascending order in one forward
// pass. The reader seeks (to the keyframe at or before the wanted frame) only when that skips
// decoding: at the start, when going backwards, and when a keyframe lies between the current
// decode position and the next wanted frame. It never decodes a whole file to get a few frames;
// stats() counts what was decoded so callers and tests can check that.
//
// Output: RGB24 (Image), converted with swscale using SWS_BITEXACT | SWS_ACCURATE_RND |
// SWS_FULL_CHR_H_INT | SWS_FULL_CHR_H_INP and the frame's own colour matrix and range (BT.601
// limited range when the file does not say), the same conversion as
//   ffmpeg -i F -sws_flags bicubic+accurate_rnd+bitexact+full_chroma_int+full_chroma_inp
//          -vf "select=eq(n\,K)" -pix_fmt rgb24 ...
// which it matches pixel-exactly. Against plain `ffmpeg -pix_fmt rgb24` (the CLI's fast unscaled
// converter, which replicates chroma) it differs at chroma edges: on the gr00t fixture mean
// absolute difference 0.75 levels, max 32; Conversion::kFfmpegDefault reproduces that output
// exactly instead.
// Native size uses bicubic chroma upsampling; resizing uses SWS_AREA when shrinking and
// SWS_BICUBIC when enlarging.
//
// Ownership: the reader owns its FFmpeg contexts and the open file; returned Images are copies.
// Thread-safety: none — use one reader per thread. Distinct readers are independent.
//
// Errors (every message names the file):
//   kNotFound         the file does not exist
//   kCorrupt          not a video FFmpeg can demux/decode (truncated, no moov, no video stream,
//                     no decoder for the codec), or the stream ends before the wanted frame
//   kInvalidArgument  a negative index, bad fps/size options
//   kInternal         FFmpeg refused an allocation or a converter setting
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace demian::video {

// How YUV becomes RGB. kAccurate (default) is bit-exact on every CPU and interpolates chroma;
// kFfmpegDefault is what the ffmpeg CLI does without -sws_flags (bicubic, fast unscaled
// converter, chroma of each 2x2 block replicated), for byte-for-byte comparisons with it.
enum class Conversion { kAccurate, kFfmpegDefault };

struct ReaderOptions {
  // Frame rate used to map an index to a time; 0 = the stream's average frame rate.
  double fps = 0;
  // Seconds from the stream's start to frame 0 (LeRobot v3.0 from_timestamp).
  double offset_seconds = 0;
  // Output size; 0,0 = native. One of them 0 keeps the aspect ratio (rounded to even).
  int width = 0;
  int height = 0;
  // libavcodec decoding threads; 1 keeps latency and memory lowest (frames are sampled sparsely).
  int threads = 1;
  Conversion conversion = Conversion::kAccurate;
};

struct StreamInfo {
  std::string codec;      // "h264", "av1", "mpeg4", ... (libavcodec's codec name)
  std::string decoder;    // the decoder used, e.g. "h264", "libdav1d"
  int width = 0;          // coded picture size
  int height = 0;
  double fps = 0;         // the rate indices are mapped with (option or stream average)
  double duration = 0;    // seconds, 0 when unknown
  int64_t frames = 0;     // frames the container declares (nb_frames), 0 when unknown
  int keyframes = 0;      // keyframes in the demuxer's index, 0 when it has none
};

struct ReaderStats {
  int64_t packets = 0;         // packets sent to the decoder
  int64_t frames_decoded = 0;  // frames the decoder produced (unwanted non-reference pictures are skipped)
  int64_t frames_returned = 0; // frames converted to RGB and handed out
  int64_t seeks = 0;
  int64_t decode_errors = 0;   // packets the decoder rejected (skipped, as ffmpeg does)
};

class VideoReader {
 public:
  static Result<std::unique_ptr<VideoReader>> Open(const std::string& path, const ReaderOptions& options = {});
  ~VideoReader();
  VideoReader(const VideoReader&) = delete;
  VideoReader& operator=(const VideoReader&) = delete;

  const StreamInfo& info() const;
  const ReaderStats& stats() const;
  const std::string& path() const;

  // Frame i (see the file comment).
  Result<Image> FrameAt(int64_t index);

  // Frames `indices` (any order, duplicates allowed), returned in the order asked; one forward
  // pass over the distinct indices in ascending order.
  Result<std::vector<Image>> Frames(const std::vector<int64_t>& indices);

 private:
  struct State;
  explicit VideoReader(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace demian::video
