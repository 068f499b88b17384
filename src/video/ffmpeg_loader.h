// ffmpeg_loader.h — FFmpeg's libraries (libavformat, libavcodec, libswscale, libavutil) are
// dlopen'ed on first use instead of being linked: they and their dependency closure (~130
// shared objects in Debian's build: every codec, TLS, SVG, ...) cost every demian process
// ~45 ms of CPU in the dynamic loader and ~20 MB of RSS, though most commands (kinematic
// annotation, inspect, report, export, eval) never touch a video. ffmpeg_loader.cc defines the
// FFmpeg functions video/ uses, each forwarding to the loaded library's symbol.
//
// The sonames come from the headers built against (libavcodec.so.<LIBAVCODEC_VERSION_MAJOR>,
// ...), so a library of another major version is never picked up. When a library cannot be
// loaded, FfmpegStatus() is NotFound naming it and dlerror(), and the forwarders fail the way FFmpeg fails
// (AVERROR(ENOSYS), nullptr) rather than crash; VideoReader::Open and Mp4Writer::Open check
// FfmpegStatus() first, so the user sees the loader's message.
//
// Thread-safety: the libraries are loaded once (std::call_once); everything here may be called
// from any thread.
#pragma once

#include "common/status.h"

namespace demian::video {

// Loads the libraries if not yet done; Ok, or NotFound naming the library and dlerror().
Status FfmpegStatus();

}  // namespace demian::video
