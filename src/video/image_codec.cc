// image_codec.cc — JPEG (libjpeg-turbo) and PNG (libpng) in memory; declared in frames.h.
#include <csetjmp>
#include <cstring>
#include <string>
#include <vector>

#include <png.h>
#include <turbojpeg.h>

#include "video/frames.h"

namespace demian::video {
namespace {

constexpr int kMaxSide = 16384;

Status CheckImage(const Image& img, const char* what) {
  if (img.width <= 0 || img.height <= 0 || img.width > kMaxSide || img.height > kMaxSide ||
      img.rgb.size() != static_cast<size_t>(img.width) * img.height * 3)
    return Status::InvalidArgument(std::string(what) + ": malformed image " + std::to_string(img.width) + "x" +
                                   std::to_string(img.height) + " with " + std::to_string(img.rgb.size()) + " bytes");
  return Status::Ok();
}

}  // namespace

Result<std::string> EncodeJpeg(const Image& img, int quality) {
  DEMIAN_RETURN_IF_ERROR(CheckImage(img, "jpeg encode"));
  if (quality < 1 || quality > 100) return Status::InvalidArgument("jpeg encode: quality " + std::to_string(quality) + " not in 1..100");
  tjhandle tj = tjInitCompress();
  if (!tj) return Status::Internal("jpeg encode: tjInitCompress failed");
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  int rc = tjCompress2(tj, img.rgb.data(), img.width, img.width * 3, img.height, TJPF_RGB, &buf, &size, TJSAMP_420,
                       quality, TJFLAG_ACCURATEDCT);
  std::string out;
  Status status;
  if (rc != 0) status = Status::Internal(std::string("jpeg encode: ") + tjGetErrorStr2(tj));
  else out.assign(reinterpret_cast<const char*>(buf), size);
  tjFree(buf);
  tjDestroy(tj);
  if (!status.ok()) return status;
  return out;
}

Result<Image> DecodeJpeg(const void* data, size_t size) {
  if (!data || size == 0) return Status::Corrupt("jpeg decode: empty input");
  if (size > (size_t{1} << 31)) return Status::Corrupt("jpeg decode: input too large");
  tjhandle tj = tjInitDecompress();
  if (!tj) return Status::Internal("jpeg decode: tjInitDecompress failed");
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  auto* bytes = static_cast<const unsigned char*>(data);
  Image img;
  Status status;
  if (tjDecompressHeader3(tj, bytes, static_cast<unsigned long>(size), &w, &h, &subsamp, &colorspace) != 0) {
    status = Status::Corrupt(std::string("jpeg decode: ") + tjGetErrorStr2(tj));
  } else if (w <= 0 || h <= 0 || w > kMaxSide || h > kMaxSide) {
    status = Status::Corrupt("jpeg decode: unsupported size " + std::to_string(w) + "x" + std::to_string(h));
  } else {
    img.width = w;
    img.height = h;
    img.rgb.resize(static_cast<size_t>(w) * h * 3);
    if (tjDecompress2(tj, bytes, static_cast<unsigned long>(size), img.rgb.data(), w, w * 3, h, TJPF_RGB,
                      TJFLAG_ACCURATEDCT) != 0 &&
        tjGetErrorCode(tj) == TJERR_FATAL)
      status = Status::Corrupt(std::string("jpeg decode: ") + tjGetErrorStr2(tj));
  }
  tjDestroy(tj);
  if (!status.ok()) return status;
  return img;
}

namespace {

void PngWrite(png_structp png, png_bytep data, png_size_t length) {
  static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<const char*>(data), length);
}
void PngFlush(png_structp) {}

struct PngReadCursor {
  const unsigned char* data;
  size_t size;
  size_t pos;
};

void PngRead(png_structp png, png_bytep out, png_size_t length) {
  auto* c = static_cast<PngReadCursor*>(png_get_io_ptr(png));
  if (length > c->size - c->pos) png_error(png, "truncated PNG");
  std::memcpy(out, c->data + c->pos, length);
  c->pos += length;
}

// libpng reports errors by longjmp; keep its message so the Status can say what went wrong.
void PngError(png_structp png, png_const_charp message) {
  auto* buf = static_cast<std::string*>(png_get_error_ptr(png));
  if (buf) *buf = message;
  png_longjmp(png, 1);
}
void PngWarning(png_structp, png_const_charp) {}

}  // namespace

Result<std::string> EncodePng(const Image& img) {
  DEMIAN_RETURN_IF_ERROR(CheckImage(img, "png encode"));
  std::string out, error;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &error, PngError, PngWarning);
  if (!png) return Status::Internal("png encode: png_create_write_struct failed");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    return Status::Internal("png encode: png_create_info_struct failed");
  }
  // Nothing with a destructor is created between setjmp and the longjmps libpng may do.
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return Status::Internal("png encode: " + error);
  }
  png_set_write_fn(png, &out, PngWrite, PngFlush);
  png_set_IHDR(png, info, img.width, img.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 6);
  png_write_info(png, info);
  for (int y = 0; y < img.height; ++y)
    png_write_row(png, const_cast<png_bytep>(img.rgb.data() + static_cast<size_t>(y) * img.width * 3));
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return out;
}

Result<Image> DecodePng(const void* data, size_t size) {
  if (!data || size < 8 || png_sig_cmp(static_cast<png_const_bytep>(data), 0, 8) != 0)
    return Status::Corrupt("png decode: not a PNG");
  // Declared before setjmp so a longjmp out of libpng still runs their destructors.
  std::string error;
  Image img;
  std::vector<png_bytep> rows;
  PngReadCursor cursor{static_cast<const unsigned char*>(data), size, 0};
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &error, PngError, PngWarning);
  if (!png) return Status::Internal("png decode: png_create_read_struct failed");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return Status::Internal("png decode: png_create_info_struct failed");
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return Status::Corrupt("png decode: " + error);
  }
  png_set_read_fn(png, &cursor, PngRead);
  png_set_user_limits(png, kMaxSide, kMaxSide);
  png_read_info(png, info);
  png_uint_32 w = png_get_image_width(png, info), h = png_get_image_height(png, info);
  int depth = png_get_bit_depth(png, info), type = png_get_color_type(png, info);
  if (depth == 16) png_set_strip_16(png);
  if (type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((type == PNG_COLOR_TYPE_GRAY || type == PNG_COLOR_TYPE_GRAY_ALPHA)) {
    if (depth < 8) png_set_expand_gray_1_2_4_to_8(png);
    png_set_gray_to_rgb(png);
  }
  if (type & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(png);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != static_cast<size_t>(w) * 3) png_error(png, "unsupported PNG pixel layout");
  img.width = static_cast<int>(w);
  img.height = static_cast<int>(h);
  img.rgb.resize(static_cast<size_t>(w) * h * 3);
  rows.resize(h);
  for (png_uint_32 y = 0; y < h; ++y) rows[y] = img.rgb.data() + static_cast<size_t>(y) * w * 3;
  png_read_image(png, rows.data());
  png_read_end(png, nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  return img;
}

}  // namespace demian::video
