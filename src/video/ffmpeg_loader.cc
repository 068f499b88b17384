// FFmpeg loaded on first use (ffmpeg_loader.h). Each DEMIAN_FFMPEG line defines one FFmpeg
// function with the signature its header declares (a mismatch is a compile error: the headers
// are included above) and forwards it to the symbol of the loaded library.
#include "video/ffmpeg_loader.h"

#include <array>
#include <cerrno>
#include <cstdarg>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/frame.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libavutil/pixdesc.h>
#include <libswscale/swscale.h>
}

#include "common/lazy_library.h"

namespace demian::video {
namespace {

enum Lib { kAvUtil, kSwScale, kAvCodec, kAvFormat, kLibCount };

#define DEMIAN_SONAME(name, major) "lib" name ".so." AV_STRINGIFY(major)

constexpr const char* kHint = "Debian: apt-get install libavformat59 libavcodec59 libswscale6 libavutil57";

// In dependency order; each library's own DT_NEEDED closure comes with it.
const std::array<LazyLibrary, kLibCount>& Libraries() {
  static const std::array<LazyLibrary, kLibCount> libs = {
      LazyLibrary(DEMIAN_SONAME("avutil", LIBAVUTIL_VERSION_MAJOR), "FFmpeg", kHint),
      LazyLibrary(DEMIAN_SONAME("swscale", LIBSWSCALE_VERSION_MAJOR), "FFmpeg", kHint),
      LazyLibrary(DEMIAN_SONAME("avcodec", LIBAVCODEC_VERSION_MAJOR), "FFmpeg", kHint),
      LazyLibrary(DEMIAN_SONAME("avformat", LIBAVFORMAT_VERSION_MAJOR), "FFmpeg", kHint)};
  return libs;
}

void* Symbol(Lib lib, const char* name) {
  return FfmpegStatus().ok() ? Libraries()[lib].Symbol(name) : nullptr;
}

}  // namespace

Status FfmpegStatus() {
  for (const LazyLibrary& lib : Libraries()) DEMIAN_RETURN_IF_ERROR(lib.status());
  return Status::Ok();
}

}  // namespace demian::video

#define DEMIAN_FFMPEG(lib, ret, name, params, args, fail)                                       \
  ret name params {                                                                             \
    using Fn = ret(*) params;                                                                   \
    static const Fn fn = reinterpret_cast<Fn>(::demian::video::Symbol(::demian::video::lib, #name)); \
    if (!fn) return fail;                                                                       \
    return fn args;                                                                             \
  }
#define DEMIAN_FFMPEG_VOID(lib, name, params, args)                                             \
  void name params {                                                                            \
    using Fn = void(*) params;                                                                  \
    static const Fn fn = reinterpret_cast<Fn>(::demian::video::Symbol(::demian::video::lib, #name)); \
    if (fn) fn args;                                                                            \
  }

extern "C" {
DEMIAN_FFMPEG(kAvFormat, int, av_find_best_stream, (AVFormatContext *ic, enum AVMediaType type, int wanted_stream_nb, int related_stream, const AVCodec **decoder_ret, int flags), (ic, type, wanted_stream_nb, related_stream, decoder_ret, flags), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvUtil, AVFrame *, av_frame_alloc, (void), (), nullptr)
DEMIAN_FFMPEG_VOID(kAvUtil, av_frame_free, (AVFrame **frame), (frame))
DEMIAN_FFMPEG(kAvUtil, int, av_frame_get_buffer, (AVFrame *frame, int align), (frame, align), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvUtil, int, av_frame_make_writable, (AVFrame *frame), (frame), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvUtil, const char *, av_get_pix_fmt_name, (enum AVPixelFormat pix_fmt), (pix_fmt), "unavailable")
DEMIAN_FFMPEG(kAvFormat, int, av_interleaved_write_frame, (AVFormatContext *s, AVPacket *pkt), (s, pkt), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvUtil, int, av_log_format_line2, (void *ptr, int level, const char *fmt, va_list vl, char *line, int line_size, int *print_prefix), (ptr, level, fmt, vl, line, line_size, print_prefix), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvUtil, int, av_log_get_level, (void), (), AVERROR(ENOSYS))
DEMIAN_FFMPEG_VOID(kAvUtil, av_log_set_callback, (void (*callback)(void*, int, const char*, va_list)), (callback))
DEMIAN_FFMPEG_VOID(kAvUtil, av_log_set_level, (int level), (level))
DEMIAN_FFMPEG(kAvUtil, int, av_opt_set, (void *obj, const char *name, const char *val, int search_flags), (obj, name, val, search_flags), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, AVPacket *, av_packet_alloc, (void), (), nullptr)
DEMIAN_FFMPEG_VOID(kAvCodec, av_packet_free, (AVPacket **pkt), (pkt))
DEMIAN_FFMPEG_VOID(kAvCodec, av_packet_rescale_ts, (AVPacket *pkt, AVRational tb_src, AVRational tb_dst), (pkt, tb_src, tb_dst))
DEMIAN_FFMPEG_VOID(kAvCodec, av_packet_unref, (AVPacket *pkt), (pkt))
DEMIAN_FFMPEG(kAvFormat, int, av_read_frame, (AVFormatContext *s, AVPacket *pkt), (s, pkt), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, av_seek_frame, (AVFormatContext *s, int stream_index, int64_t timestamp, int flags), (s, stream_index, timestamp, flags), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvUtil, int, av_strerror, (int errnum, char *errbuf, size_t errbuf_size), (errnum, errbuf, errbuf_size), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, av_write_trailer, (AVFormatContext *s), (s), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, AVCodecContext *, avcodec_alloc_context3, (const AVCodec *codec), (codec), nullptr)
DEMIAN_FFMPEG(kAvCodec, const AVCodec *, avcodec_find_encoder, (enum AVCodecID id), (id), nullptr)
DEMIAN_FFMPEG(kAvCodec, const AVCodec *, avcodec_find_encoder_by_name, (const char *name), (name), nullptr)
DEMIAN_FFMPEG_VOID(kAvCodec, avcodec_flush_buffers, (AVCodecContext *avctx), (avctx))
DEMIAN_FFMPEG_VOID(kAvCodec, avcodec_free_context, (AVCodecContext **avctx), (avctx))
DEMIAN_FFMPEG(kAvCodec, const char *, avcodec_get_name, (enum AVCodecID id), (id), "unavailable")
DEMIAN_FFMPEG(kAvCodec, int, avcodec_open2, (AVCodecContext *avctx, const AVCodec *codec, AVDictionary **options), (avctx, codec, options), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, int, avcodec_parameters_from_context, (AVCodecParameters *par, const AVCodecContext *codec), (par, codec), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, int, avcodec_parameters_to_context, (AVCodecContext *codec, const AVCodecParameters *par), (codec, par), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, int, avcodec_receive_frame, (AVCodecContext *avctx, AVFrame *frame), (avctx, frame), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, int, avcodec_receive_packet, (AVCodecContext *avctx, AVPacket *avpkt), (avctx, avpkt), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, int, avcodec_send_frame, (AVCodecContext *avctx, const AVFrame *frame), (avctx, frame), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvCodec, int, avcodec_send_packet, (AVCodecContext *avctx, const AVPacket *avpkt), (avctx, avpkt), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, avformat_alloc_output_context2, (AVFormatContext **ctx, const AVOutputFormat *oformat, const char *format_name, const char *filename), (ctx, oformat, format_name, filename), AVERROR(ENOSYS))
DEMIAN_FFMPEG_VOID(kAvFormat, avformat_close_input, (AVFormatContext **s), (s))
DEMIAN_FFMPEG(kAvFormat, int, avformat_find_stream_info, (AVFormatContext *ic, AVDictionary **options), (ic, options), AVERROR(ENOSYS))
DEMIAN_FFMPEG_VOID(kAvFormat, avformat_free_context, (AVFormatContext *s), (s))
DEMIAN_FFMPEG(kAvFormat, int, avformat_index_get_entries_count, (const AVStream *st), (st), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, const AVIndexEntry *, avformat_index_get_entry, (AVStream *st, int idx), (st, idx), nullptr)
DEMIAN_FFMPEG(kAvFormat, const AVIndexEntry *, avformat_index_get_entry_from_timestamp, (AVStream *st, int64_t wanted_timestamp, int flags), (st, wanted_timestamp, flags), nullptr)
DEMIAN_FFMPEG(kAvFormat, AVStream *, avformat_new_stream, (AVFormatContext *s, const AVCodec *c), (s, c), nullptr)
DEMIAN_FFMPEG(kAvFormat, int, avformat_open_input, (AVFormatContext **ps, const char *url, const AVInputFormat *fmt, AVDictionary **options), (ps, url, fmt, options), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, avformat_seek_file, (AVFormatContext *s, int stream_index, int64_t min_ts, int64_t ts, int64_t max_ts, int flags), (s, stream_index, min_ts, ts, max_ts, flags), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, avformat_write_header, (AVFormatContext *s, AVDictionary **options), (s, options), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, avio_closep, (AVIOContext **s), (s), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kAvFormat, int, avio_open, (AVIOContext **s, const char *url, int flags), (s, url, flags), AVERROR(ENOSYS))
DEMIAN_FFMPEG_VOID(kSwScale, sws_freeContext, (struct SwsContext *swsContext), (swsContext))
DEMIAN_FFMPEG(kSwScale, struct SwsContext *, sws_getCachedContext, (struct SwsContext *context, int srcW, int srcH, enum AVPixelFormat srcFormat, int dstW, int dstH, enum AVPixelFormat dstFormat, int flags, SwsFilter *srcFilter, SwsFilter *dstFilter, const double *param), (context, srcW, srcH, srcFormat, dstW, dstH, dstFormat, flags, srcFilter, dstFilter, param), nullptr)
DEMIAN_FFMPEG(kSwScale, const int *, sws_getCoefficients, (int colorspace), (colorspace), nullptr)
DEMIAN_FFMPEG(kSwScale, struct SwsContext *, sws_getContext, (int srcW, int srcH, enum AVPixelFormat srcFormat, int dstW, int dstH, enum AVPixelFormat dstFormat, int flags, SwsFilter *srcFilter, SwsFilter *dstFilter, const double *param), (srcW, srcH, srcFormat, dstW, dstH, dstFormat, flags, srcFilter, dstFilter, param), nullptr)
DEMIAN_FFMPEG(kSwScale, int, sws_scale, (struct SwsContext *c, const uint8_t *const srcSlice[], const int srcStride[], int srcSliceY, int srcSliceH, uint8_t *const dst[], const int dstStride[]), (c, srcSlice, srcStride, srcSliceY, srcSliceH, dst, dstStride), AVERROR(ENOSYS))
DEMIAN_FFMPEG(kSwScale, int, sws_setColorspaceDetails, (struct SwsContext *c, const int inv_table[4], int srcRange, const int table[4], int dstRange, int brightness, int contrast, int saturation), (c, inv_table, srcRange, table, dstRange, brightness, contrast, saturation), AVERROR(ENOSYS))
}  // extern "C"
