// encoder.h — writes RGB frames to an H.264 (or, without libx264, MPEG-4 part 2) mp4 file.
//
// The sample dataset generator (sample/) uses this to write LeRobot v3.0 videos, where many
// episodes are concatenated into one file; a caller appends every episode's frames in order and
// records each episode's [from, to) time range itself (frame n is at n / fps seconds).
//
// Encoding: libx264, preset veryfast, CRF 23, yuv420p, one keyframe every 2 s (2 * fps frames),
// constant frame rate with time base 1/fps, single-threaded so the output bytes depend only on
// the input. When libavcodec has no libx264, mpeg4 (part 2, q-scale 3) is used instead;
// codec_name() says which one the file holds ("h264" or "mpeg4").
//
// Ownership: an Mp4Writer owns its FFmpeg contexts and the open file; it is movable, not
// copyable. The destructor of a writer that was not closed finishes the file as Close() does
// (ignoring errors); call Close() to learn whether the trailer was written.
// Thread-safety: one writer per thread; distinct writers are independent.
//
// Errors: kInvalidArgument for a bad size/fps or a frame whose size differs from the writer's
// (width and height must be even and in [2, 8192], fps in [1, 1000]); kIo when the file cannot
// be created or written; kInternal when FFmpeg refuses an encoder setting.
#pragma once

#include <memory>
#include <string>

#include "common/image.h"
#include "common/status.h"

namespace demian::video {

class Mp4Writer {
 public:
  static Result<Mp4Writer> Open(const std::string& path, int width, int height, int fps);

  ~Mp4Writer();
  Mp4Writer(Mp4Writer&& other) noexcept;
  Mp4Writer& operator=(Mp4Writer&& other) noexcept;
  Mp4Writer(const Mp4Writer&) = delete;
  Mp4Writer& operator=(const Mp4Writer&) = delete;

  // Appends one frame (RGB, the writer's width x height).
  Status Write(const Image& frame);
  // Flushes the encoder and writes the mp4 trailer. Further calls do nothing and return OK.
  Status Close();

  // Frames written so far.
  int64_t frames() const;
  // "h264" or "mpeg4": the codec of the stream (as ffprobe names it).
  const std::string& codec_name() const;

 private:
  struct State;
  explicit Mp4Writer(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

// True when libavcodec can encode H.264 with libx264 on this machine.
bool HaveH264Encoder();

}  // namespace demian::video
