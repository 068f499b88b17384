// av_error.h — FFmpeg error codes as text, for the video readers and writers (internal header).
// Thread-safety: pure function.
#pragma once

#include <string>

extern "C" {
#include <libavutil/error.h>
}

namespace demian::video {

inline std::string AvError(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(err, buf, sizeof(buf));
  return buf;
}

}  // namespace demian::video
