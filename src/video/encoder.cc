#include "video/encoder.h"
#include "video/av_error.h"
#include "video/ffmpeg_loader.h"

#include <string>
#include <utility>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace demian::video {

struct Mp4Writer::State {
  std::string path;
  std::string codec;
  int width = 0;
  int height = 0;
  int64_t frames = 0;
  bool header_written = false;
  bool closed = false;
  AVFormatContext* fmt = nullptr;
  AVCodecContext* enc = nullptr;
  AVStream* stream = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;

  ~State() {
    sws_freeContext(sws);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&enc);
    if (fmt != nullptr) {
      if (fmt->pb != nullptr) avio_closep(&fmt->pb);
      avformat_free_context(fmt);
    }
  }

  // Sends `f` (nullptr = flush) and writes every packet the encoder hands back.
  Status Encode(AVFrame* f) {
    int rc = avcodec_send_frame(enc, f);
    if (rc < 0) return Status::Internal(path + ": encoder refused a frame: " + AvError(rc));
    while (true) {
      rc = avcodec_receive_packet(enc, packet);
      if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return Status::Ok();
      if (rc < 0) return Status::Internal(path + ": encoding failed: " + AvError(rc));
      av_packet_rescale_ts(packet, enc->time_base, stream->time_base);
      packet->stream_index = stream->index;
      rc = av_interleaved_write_frame(fmt, packet);  // takes ownership of the packet's data
      if (rc < 0) return Status::Io(path + ": cannot write video packet: " + AvError(rc));
    }
  }
};

bool HaveH264Encoder() { return avcodec_find_encoder_by_name("libx264") != nullptr; }

Mp4Writer::Mp4Writer(std::unique_ptr<State> state) : state_(std::move(state)) {}
Mp4Writer::~Mp4Writer() {
  if (state_ != nullptr) (void)Close();
}
Mp4Writer::Mp4Writer(Mp4Writer&& other) noexcept = default;
Mp4Writer& Mp4Writer::operator=(Mp4Writer&& other) noexcept {
  if (this != &other) {
    if (state_ != nullptr) (void)Close();
    state_ = std::move(other.state_);
  }
  return *this;
}

int64_t Mp4Writer::frames() const { return state_ ? state_->frames : 0; }
const std::string& Mp4Writer::codec_name() const {
  static const std::string kNone;
  return state_ ? state_->codec : kNone;
}

Result<Mp4Writer> Mp4Writer::Open(const std::string& path, int width, int height, int fps) {
  if (width < 2 || height < 2 || width > 8192 || height > 8192 || width % 2 != 0 || height % 2 != 0) {
    return Status::InvalidArgument(path + ": video size " + std::to_string(width) + "x" + std::to_string(height) +
                                   " must be even and between 2 and 8192");
  }
  if (fps < 1 || fps > 1000) {
    return Status::InvalidArgument(path + ": fps " + std::to_string(fps) + " must be in [1, 1000]");
  }
  if (Status st = FfmpegStatus(); !st.ok()) return st.WithContext(path);
  // libx264 reports its settings and statistics at AV_LOG_INFO, FFmpeg's default level, which
  // would flood stderr with a dozen lines per file; keep warnings unless someone chose a level.
  if (av_log_get_level() == AV_LOG_INFO) av_log_set_level(AV_LOG_WARNING);
  auto s = std::make_unique<State>();
  s->path = path;
  s->width = width;
  s->height = height;

  int rc = avformat_alloc_output_context2(&s->fmt, nullptr, "mp4", path.c_str());
  if (rc < 0 || s->fmt == nullptr) return Status::Internal(path + ": no mp4 muxer: " + AvError(rc));

  const AVCodec* codec = avcodec_find_encoder_by_name("libx264");
  s->codec = "h264";
  if (codec == nullptr) {
    codec = avcodec_find_encoder(AV_CODEC_ID_MPEG4);
    s->codec = "mpeg4";
  }
  if (codec == nullptr) return Status::Internal(path + ": libavcodec has neither libx264 nor mpeg4 encoders");

  s->enc = avcodec_alloc_context3(codec);
  if (s->enc == nullptr) return Status::Internal(path + ": cannot allocate encoder context");
  s->enc->width = width;
  s->enc->height = height;
  s->enc->pix_fmt = AV_PIX_FMT_YUV420P;
  s->enc->time_base = AVRational{1, fps};
  s->enc->framerate = AVRational{fps, 1};
  s->enc->gop_size = 2 * fps;
  s->enc->thread_count = 1;  // output bytes then depend only on the input frames
  s->enc->color_range = AVCOL_RANGE_MPEG;
  s->enc->colorspace = AVCOL_SPC_SMPTE170M;  // what swscale's default RGB->YUV matrix produces
  s->enc->color_primaries = AVCOL_PRI_SMPTE170M;
  s->enc->color_trc = AVCOL_TRC_SMPTE170M;
  if (s->codec == "h264") {
    av_opt_set(s->enc->priv_data, "preset", "veryfast", 0);
    av_opt_set(s->enc->priv_data, "crf", "23", 0);
  } else {
    s->enc->flags |= AV_CODEC_FLAG_QSCALE;
    s->enc->global_quality = FF_QP2LAMBDA * 3;
  }
  if (s->fmt->oformat->flags & AVFMT_GLOBALHEADER) s->enc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;

  rc = avcodec_open2(s->enc, codec, nullptr);
  if (rc < 0) return Status::Internal(path + ": cannot open " + s->codec + " encoder: " + AvError(rc));

  s->stream = avformat_new_stream(s->fmt, nullptr);
  if (s->stream == nullptr) return Status::Internal(path + ": cannot add a video stream");
  s->stream->time_base = s->enc->time_base;
  s->stream->avg_frame_rate = s->enc->framerate;
  rc = avcodec_parameters_from_context(s->stream->codecpar, s->enc);
  if (rc < 0) return Status::Internal(path + ": cannot copy codec parameters: " + AvError(rc));

  rc = avio_open(&s->fmt->pb, path.c_str(), AVIO_FLAG_WRITE);
  if (rc < 0) return Status::Io(path + ": cannot create video file: " + AvError(rc));
  rc = avformat_write_header(s->fmt, nullptr);
  if (rc < 0) return Status::Io(path + ": cannot write mp4 header: " + AvError(rc));
  s->header_written = true;

  s->frame = av_frame_alloc();
  s->packet = av_packet_alloc();
  if (s->frame == nullptr || s->packet == nullptr) return Status::Internal(path + ": out of memory");
  s->frame->format = AV_PIX_FMT_YUV420P;
  s->frame->width = width;
  s->frame->height = height;
  rc = av_frame_get_buffer(s->frame, 0);
  if (rc < 0) return Status::Internal(path + ": cannot allocate a frame: " + AvError(rc));

  s->sws = sws_getContext(width, height, AV_PIX_FMT_RGB24, width, height, AV_PIX_FMT_YUV420P,
                          SWS_BICUBIC | SWS_ACCURATE_RND, nullptr, nullptr, nullptr);
  if (s->sws == nullptr) return Status::Internal(path + ": cannot create RGB->YUV converter");
  return Mp4Writer(std::move(s));
}

Status Mp4Writer::Write(const Image& image) {
  if (state_ == nullptr || state_->closed) return Status::Internal("Mp4Writer::Write after Close");
  State& s = *state_;
  if (image.width != s.width || image.height != s.height ||
      image.rgb.size() != static_cast<size_t>(s.width) * s.height * 3) {
    return Status::InvalidArgument(s.path + ": frame is " + std::to_string(image.width) + "x" +
                                   std::to_string(image.height) + ", the video is " + std::to_string(s.width) +
                                   "x" + std::to_string(s.height));
  }
  // The encoder may still reference the previous frame's buffers.
  int rc = av_frame_make_writable(s.frame);
  if (rc < 0) return Status::Internal(s.path + ": cannot reuse frame buffer: " + AvError(rc));
  const uint8_t* src[1] = {image.rgb.data()};
  const int src_stride[1] = {3 * s.width};
  sws_scale(s.sws, src, src_stride, 0, s.height, s.frame->data, s.frame->linesize);
  s.frame->pts = s.frames;
  DEMIAN_RETURN_IF_ERROR(s.Encode(s.frame));
  ++s.frames;
  return Status::Ok();
}

Status Mp4Writer::Close() {
  if (state_ == nullptr || state_->closed) return Status::Ok();
  State& s = *state_;
  s.closed = true;
  Status flushed = s.Encode(nullptr);
  int rc = s.header_written ? av_write_trailer(s.fmt) : 0;
  int close_rc = s.fmt->pb != nullptr ? avio_closep(&s.fmt->pb) : 0;
  DEMIAN_RETURN_IF_ERROR(flushed);
  if (rc < 0) return Status::Io(s.path + ": cannot write mp4 trailer: " + AvError(rc));
  if (close_rc < 0) return Status::Io(s.path + ": cannot close video file: " + AvError(close_rc));
  return Status::Ok();
}

}  // namespace demian::video
