// reader.cc — FFmpeg demux/decode/convert behind VideoReader; see reader.h for the contract.
#include "video/reader.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/pixdesc.h>
#include <libswscale/swscale.h>
}

#include "common/log.h"
#include "video/av_error.h"
#include "video/ffmpeg_loader.h"

namespace demian::video {
namespace {

// Largest picture we convert: bounds the memory a hostile file can make us allocate.
constexpr int kMaxDimension = 16384;
constexpr int64_t kMaxPixels = int64_t{1} << 28;

// Seeking to a keyframe only pays when it skips at least this many frames of forward decoding
// (a seek costs a decoder flush and refilling the reorder delay).
constexpr double kMinSeekGainFrames = 4;

// Frames either side of a wanted frame that are always decoded (see State::wanted_pts).
constexpr double kKeepFrames = 1.5;

struct FrameDeleter {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};
using FramePtr = std::unique_ptr<AVFrame, FrameDeleter>;

int64_t FramePts(const AVFrame* f) {
  return f->best_effort_timestamp != AV_NOPTS_VALUE ? f->best_effort_timestamp : f->pts;
}

// FFmpeg's own log lines would duplicate (and precede) the Status we return; keep them at debug.
void LogFromFfmpeg(void* avcl, int level, const char* fmt, va_list args) {
  if (level > AV_LOG_WARNING || !spdlog::should_log(spdlog::level::debug)) return;
  char line[1024];
  int print_prefix = 1;
  av_log_format_line2(avcl, level, fmt, args, line, sizeof(line), &print_prefix);
  std::string text(line);
  while (!text.empty() && text.back() == '\n') text.pop_back();
  spdlog::debug("ffmpeg: {}", text);
}

}  // namespace

struct VideoReader::State {
  std::string path;
  ReaderOptions options;
  StreamInfo info;
  ReaderStats stats;

  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;
  int stream_index = -1;
  AVRational time_base{1, 1};
  int64_t start_pts = 0;
  double ticks_per_frame = 1;  // stream time-base ticks per frame at info.fps
  // Demuxer index timestamps are decode times (mov), which run up to the reorder delay ahead of
  // presentation times; keyframe look-ups subtract this so they do not pick a keyframe whose
  // picture comes after the target.
  int64_t reorder_ticks = 0;

  // Decode position. `positioned` is false before the first seek and after the decoder drained.
  bool positioned = false;
  bool draining = false;     // the demuxer is exhausted and the decoder was sent the flush packet
  bool exhausted = false;    // the decoder has returned every frame
  int64_t last_packet_dts = std::numeric_limits<int64_t>::min();
  int64_t last_read_error = 0;
  FramePtr previous;         // the last frame decoded (a candidate for the next target)
  FramePtr current;
  // Presentation times of the frames the current Frames() call wants, ascending. A packet more
  // than kKeepFrames frames from all of them is decoded with skip_frame = AVDISCARD_NONREF: a
  // picture no other picture references is not needed to reconstruct the wanted ones (H.264
  // B-frames outside the pyramid: ~45% of the frames of a default libx264 stream).
  std::vector<int64_t> wanted_pts;

  ~State() {
    sws_freeContext(sws);
    av_packet_free(&packet);
    avcodec_free_context(&codec);
    avformat_close_input(&format);
  }

  Status Fail(StatusCode code, const std::string& what) const { return Status(code, path + ": " + what); }

  int64_t TargetPts(int64_t index) const {
    double seconds = options.offset_seconds + static_cast<double>(index) / info.fps;
    return start_pts + std::llround(seconds * time_base.den / time_base.num);
  }

  Status Seek(int64_t target_pts) {
    ++stats.seeks;
    int ret = av_seek_frame(format, stream_index, target_pts, AVSEEK_FLAG_BACKWARD);
    if (ret < 0) {
      // Some demuxers cannot seek by timestamp before the first keyframe; the start always works.
      ret = avformat_seek_file(format, stream_index, std::numeric_limits<int64_t>::min(), start_pts, start_pts, 0);
      if (ret < 0) return Fail(StatusCode::kCorrupt, "cannot seek: " + AvError(ret));
    }
    avcodec_flush_buffers(codec);
    positioned = true;
    draining = false;
    exhausted = false;
    last_packet_dts = std::numeric_limits<int64_t>::min();
    last_read_error = 0;
    previous.reset();
    current.reset();
    return Status::Ok();
  }

  // Decodes the next frame in presentation order into `current` (the old one moves to
  // `previous`). Returns false at the end of the stream.
  Result<bool> Next() {
    if (exhausted) return false;
    FramePtr frame(av_frame_alloc());
    if (!frame) return Fail(StatusCode::kInternal, "out of memory");
    int errors_in_a_row = 0;
    while (true) {
      int ret = avcodec_receive_frame(codec, frame.get());
      if (ret == 0) {
        ++stats.frames_decoded;
        previous = std::move(current);
        current = std::move(frame);
        return true;
      }
      if (ret == AVERROR_EOF) {
        exhausted = true;
        return false;
      }
      if (ret != AVERROR(EAGAIN)) {
        // A frame the decoder cannot reconstruct: skip it, as the ffmpeg CLI does (but do not
        // spin on a decoder that keeps failing while draining).
        ++stats.decode_errors;
        if (draining && ++errors_in_a_row < 64) continue;
      }
      if (draining) {
        exhausted = true;  // defensive: a decoder that neither returns frames nor EOF
        return false;
      }
      ret = av_read_frame(format, packet);
      if (ret < 0) {
        // End of file or a read error (a truncated file ends this way): flush what is buffered.
        if (ret != AVERROR_EOF) last_read_error = ret;
        draining = true;
        avcodec_send_packet(codec, nullptr);
        continue;
      }
      if (packet->stream_index != stream_index) {
        av_packet_unref(packet);
        continue;
      }
      if (packet->dts != AV_NOPTS_VALUE) last_packet_dts = packet->dts;
      ++stats.packets;
      codec->skip_frame = Needed(packet->pts) ? AVDISCARD_DEFAULT : AVDISCARD_NONREF;
      ret = avcodec_send_packet(codec, packet);
      av_packet_unref(packet);
      if (ret < 0 && ret != AVERROR(EAGAIN)) ++stats.decode_errors;
    }
  }

  // Whether the picture of a packet presented at `pts` may be one of (or next to) the wanted
  // frames: within kKeepFrames frames of a wanted time, so the nearest-frame pick in Serve sees
  // the same neighbours as without skipping. Unknown times are always decoded.
  bool Needed(int64_t pts) const {
    if (pts == AV_NOPTS_VALUE || wanted_pts.empty()) return true;
    const double margin = kKeepFrames * ticks_per_frame;
    auto it = std::lower_bound(wanted_pts.begin(), wanted_pts.end(), pts);
    if (it != wanted_pts.end() && static_cast<double>(*it - pts) <= margin) return true;
    return it != wanted_pts.begin() && static_cast<double>(pts - *(it - 1)) <= margin;
  }

  // True when a keyframe after the current read position and at or before `target_pts` would
  // skip enough decoding to pay for a seek.
  bool SeekPays(int64_t target_pts) const {
    AVStream* st = format->streams[stream_index];
    const AVIndexEntry* e =
        avformat_index_get_entry_from_timestamp(st, target_pts - reorder_ticks, AVSEEK_FLAG_BACKWARD);
    if (!e || last_packet_dts == std::numeric_limits<int64_t>::min()) return false;
    return static_cast<double>(e->timestamp - last_packet_dts) >= kMinSeekGainFrames * ticks_per_frame;
  }

  Result<Image> Convert(const AVFrame* f) {
    int out_w = options.width, out_h = options.height;
    if (out_w == 0 && out_h == 0) {
      out_w = f->width;
      out_h = f->height;
    } else if (out_w == 0) {
      out_w = std::max(2, static_cast<int>(std::lround(static_cast<double>(f->width) * out_h / f->height / 2)) * 2);
    } else if (out_h == 0) {
      out_h = std::max(2, static_cast<int>(std::lround(static_cast<double>(f->height) * out_w / f->width / 2)) * 2);
    }
    bool resize = out_w != f->width || out_h != f->height;
    int algorithm = !resize ? SWS_BICUBIC : (out_w <= f->width && out_h <= f->height) ? SWS_AREA : SWS_BICUBIC;
    int flags = algorithm | SWS_BITEXACT;
    if (options.conversion == Conversion::kAccurate) flags |= SWS_ACCURATE_RND | SWS_FULL_CHR_H_INT | SWS_FULL_CHR_H_INP;
    auto src_fmt = static_cast<AVPixelFormat>(f->format);
    // The deprecated yuvj* formats mean full range; swscale wants the plain format plus a range.
    bool full_range = f->color_range == AVCOL_RANGE_JPEG;
    switch (src_fmt) {
      case AV_PIX_FMT_YUVJ420P: src_fmt = AV_PIX_FMT_YUV420P; full_range = true; break;
      case AV_PIX_FMT_YUVJ422P: src_fmt = AV_PIX_FMT_YUV422P; full_range = true; break;
      case AV_PIX_FMT_YUVJ444P: src_fmt = AV_PIX_FMT_YUV444P; full_range = true; break;
      case AV_PIX_FMT_YUVJ440P: src_fmt = AV_PIX_FMT_YUV440P; full_range = true; break;
      default: break;
    }
    sws = sws_getCachedContext(sws, f->width, f->height, src_fmt, out_w, out_h, AV_PIX_FMT_RGB24, flags,
                               nullptr, nullptr, nullptr);
    if (!sws) {
      const char* name = av_get_pix_fmt_name(src_fmt);
      return Fail(StatusCode::kInternal, std::string("swscale cannot convert ") + (name ? name : "?") + " to rgb24");
    }
    int colorspace = f->colorspace == AVCOL_SPC_UNSPECIFIED ? SWS_CS_DEFAULT : static_cast<int>(f->colorspace);
    const int* coefficients = sws_getCoefficients(colorspace);
    // Brightness 0, contrast and saturation 1.0 in 16.16 fixed point: the library defaults.
    sws_setColorspaceDetails(sws, coefficients, full_range ? 1 : 0, sws_getCoefficients(SWS_CS_DEFAULT), 1, 0,
                             1 << 16, 1 << 16);
    Image img;
    img.width = out_w;
    img.height = out_h;
    img.rgb.resize(static_cast<size_t>(out_w) * out_h * 3);
    uint8_t* dst[4] = {img.rgb.data(), nullptr, nullptr, nullptr};
    int dst_stride[4] = {out_w * 3, 0, 0, 0};
    int rows = sws_scale(sws, f->data, f->linesize, 0, f->height, dst, dst_stride);
    if (rows != out_h) return Fail(StatusCode::kInternal, "swscale produced " + std::to_string(rows) + " rows");
    ++stats.frames_returned;
    return img;
  }

  double Pts(const FramePtr& f) const { return static_cast<double>(FramePts(f.get())); }

  // Seeks so that the first frame decoded (left in `current`) is at or before `target`, or is the
  // first frame of the stream. In streams with B-frames the demuxer's keyframe timestamps are
  // decode times, which can put a seek one GOP too late; then it backs off and seeks earlier.
  Status SeekBefore(int64_t target) {
    const double half = ticks_per_frame / 2;
    // av_seek_frame takes presentation times (mov converts them to its decode-time index itself).
    int64_t seek_pts = target;
    int64_t back_off = std::max<int64_t>(static_cast<int64_t>(std::ceil(ticks_per_frame)),
                                         time_base.den / time_base.num);  // about one second
    bool at_start = false;
    while (true) {
      DEMIAN_RETURN_IF_ERROR(Seek(seek_pts));
      DEMIAN_ASSIGN_OR_RETURN(bool got, Next());
      if ((got && Pts(current) <= target + half) || at_start) return Status::Ok();
      if (seek_pts - back_off <= start_pts) {
        at_start = true;
        seek_pts = start_pts - back_off;  // before every keyframe; Seek() falls back to the start
      } else {
        seek_pts -= back_off;
        back_off *= 2;
      }
    }
  }

  // Converts the frame presented nearest each wanted time; `wanted` = (index, pts) ascending.
  Status Serve(const std::vector<std::pair<int64_t, int64_t>>& wanted, std::map<int64_t, Image>& result) {
    const double half = ticks_per_frame / 2;
    wanted_pts.clear();
    for (const auto& w : wanted) wanted_pts.push_back(w.second);
    std::sort(wanted_pts.begin(), wanted_pts.end());
    for (const auto& [index, target] : wanted) {
      const double t = static_cast<double>(target);
      bool seek = !positioned;
      if (!seek && current && Pts(current) > t + half) seek = true;  // going backwards
      if (!seek && !exhausted && SeekPays(target)) seek = true;      // a keyframe shortcut ahead
      if (seek) DEMIAN_RETURN_IF_ERROR(SeekBefore(target));
      while (!current || Pts(current) < t) {
        DEMIAN_ASSIGN_OR_RETURN(bool got, Next());
        if (!got) break;
      }
      const AVFrame* pick = nullptr;
      if (current && Pts(current) >= t) {
        double d_cur = Pts(current) - t;
        double d_prev = previous ? t - Pts(previous) : std::numeric_limits<double>::infinity();
        pick = d_prev <= d_cur ? previous.get() : current.get();
        if (std::min(d_prev, d_cur) > half && !previous)
          return Fail(StatusCode::kCorrupt, "no frame at index " + std::to_string(index) + ": the video starts at " +
                                                std::to_string((Pts(current) - start_pts) * av_q2d(time_base)) + " s");
      } else if (current && t - Pts(current) <= half) {
        pick = current.get();  // the last frame of the stream
      } else {
        std::string why = last_read_error ? " (read error: " + AvError(static_cast<int>(last_read_error)) + ")"
                          : info.frames > std::llround(options.offset_seconds * info.fps) + index ? " although the container declares " + std::to_string(info.frames) +
                                                      " frames: the file is truncated or corrupt"
                                                : "";
        return Fail(StatusCode::kCorrupt, "the video ends before frame " + std::to_string(index) + why);
      }
      DEMIAN_ASSIGN_OR_RETURN(Image img, Convert(pick));
      result.emplace(index, std::move(img));
    }
    return Status::Ok();
  }
};

VideoReader::VideoReader(std::unique_ptr<State> state) : state_(std::move(state)) {}
VideoReader::~VideoReader() = default;

const StreamInfo& VideoReader::info() const { return state_->info; }
const ReaderStats& VideoReader::stats() const { return state_->stats; }
const std::string& VideoReader::path() const { return state_->path; }

Result<std::unique_ptr<VideoReader>> VideoReader::Open(const std::string& path, const ReaderOptions& options) {
  if (Status s = FfmpegStatus(); !s.ok()) return s.WithContext(path);
  static std::once_flag log_once;
  std::call_once(log_once, [] { av_log_set_callback(LogFromFfmpeg); });
  auto st = std::make_unique<State>();
  st->path = path;
  st->options = options;
  if (options.fps < 0 || !std::isfinite(options.fps)) return st->Fail(StatusCode::kInvalidArgument, "bad fps");
  if (!std::isfinite(options.offset_seconds) || options.offset_seconds < 0)
    return st->Fail(StatusCode::kInvalidArgument, "bad time offset " + std::to_string(options.offset_seconds));
  if (options.width < 0 || options.height < 0 || options.width > kMaxDimension || options.height > kMaxDimension)
    return st->Fail(StatusCode::kInvalidArgument,
                    "bad output size " + std::to_string(options.width) + "x" + std::to_string(options.height));
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return st->Fail(StatusCode::kNotFound, "no such video file");

  int ret = avformat_open_input(&st->format, path.c_str(), nullptr, nullptr);
  if (ret < 0) return st->Fail(StatusCode::kCorrupt, "cannot open video: " + AvError(ret));
  ret = avformat_find_stream_info(st->format, nullptr);
  if (ret < 0) return st->Fail(StatusCode::kCorrupt, "cannot read stream info: " + AvError(ret));
  const AVCodec* decoder = nullptr;
  ret = av_find_best_stream(st->format, AVMEDIA_TYPE_VIDEO, -1, -1, &decoder, 0);
  if (ret == AVERROR_STREAM_NOT_FOUND) return st->Fail(StatusCode::kCorrupt, "no video stream");
  if (ret < 0 || !decoder) return st->Fail(StatusCode::kCorrupt, "no decoder for the video stream: " + AvError(ret));
  st->stream_index = ret;
  for (unsigned i = 0; i < st->format->nb_streams; ++i)
    if (static_cast<int>(i) != st->stream_index) st->format->streams[i]->discard = AVDISCARD_ALL;
  AVStream* stream = st->format->streams[st->stream_index];
  st->time_base = stream->time_base;
  if (st->time_base.num <= 0 || st->time_base.den <= 0) return st->Fail(StatusCode::kCorrupt, "bad stream time base");
  st->start_pts = stream->start_time != AV_NOPTS_VALUE ? stream->start_time : 0;

  const AVCodecParameters* par = stream->codecpar;
  if (par->width <= 0 || par->height <= 0 || par->width > kMaxDimension || par->height > kMaxDimension ||
      int64_t{par->width} * par->height > kMaxPixels)
    return st->Fail(StatusCode::kCorrupt,
                    "unsupported picture size " + std::to_string(par->width) + "x" + std::to_string(par->height));

  st->codec = avcodec_alloc_context3(decoder);
  if (!st->codec) return st->Fail(StatusCode::kInternal, "out of memory");
  ret = avcodec_parameters_to_context(st->codec, par);
  if (ret < 0) return st->Fail(StatusCode::kCorrupt, "bad codec parameters: " + AvError(ret));
  st->codec->pkt_timebase = st->time_base;
  st->codec->thread_count = std::max(0, options.threads);
  ret = avcodec_open2(st->codec, decoder, nullptr);
  if (ret < 0) return st->Fail(StatusCode::kCorrupt, std::string("cannot open decoder ") + decoder->name + ": " + AvError(ret));
  st->packet = av_packet_alloc();
  if (!st->packet) return st->Fail(StatusCode::kInternal, "out of memory");

  StreamInfo& info = st->info;
  info.codec = avcodec_get_name(par->codec_id);
  info.decoder = decoder->name;
  info.width = par->width;
  info.height = par->height;
  AVRational rate = stream->avg_frame_rate.num > 0 ? stream->avg_frame_rate : stream->r_frame_rate;
  info.fps = options.fps > 0 ? options.fps : (rate.num > 0 && rate.den > 0 ? av_q2d(rate) : 0);
  if (!(info.fps > 0) || info.fps > 10000) return st->Fail(StatusCode::kCorrupt, "unknown frame rate");
  if (stream->duration != AV_NOPTS_VALUE) info.duration = stream->duration * av_q2d(st->time_base);
  else if (st->format->duration != AV_NOPTS_VALUE) info.duration = st->format->duration / double(AV_TIME_BASE);
  info.frames = stream->nb_frames;
  int entries = avformat_index_get_entries_count(stream);
  for (int i = 0; i < entries; ++i) {
    const AVIndexEntry* e = avformat_index_get_entry(stream, i);
    if (e && (e->flags & AVINDEX_KEYFRAME)) ++info.keyframes;
  }
  st->ticks_per_frame = 1.0 / info.fps / av_q2d(st->time_base);
  st->reorder_ticks = static_cast<int64_t>(std::ceil(std::max(0, par->video_delay) * st->ticks_per_frame));
  return std::unique_ptr<VideoReader>(new VideoReader(std::move(st)));
}

Result<Image> VideoReader::FrameAt(int64_t index) {
  DEMIAN_ASSIGN_OR_RETURN(auto frames, Frames({index}));
  return std::move(frames[0]);
}

Result<std::vector<Image>> VideoReader::Frames(const std::vector<int64_t>& indices) {
  std::vector<std::pair<int64_t, int64_t>> wanted;
  for (int64_t i : indices) {
    if (i < 0) return state_->Fail(StatusCode::kInvalidArgument, "negative frame index " + std::to_string(i));
    wanted.emplace_back(i, state_->TargetPts(i));
  }
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  std::map<int64_t, Image> decoded;
  DEMIAN_RETURN_IF_ERROR(state_->Serve(wanted, decoded));
  std::vector<Image> out;
  out.reserve(indices.size());
  for (int64_t i : indices) out.push_back(decoded.at(i));
  return out;
}

}  // namespace demian::video
