// Mp4Writer tests: the file it writes is read back with the ffprobe/ffmpeg command-line tools,
// an independent decoder.
#include "video/encoder.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

#include "testing/testing.h"

namespace demian::video {
namespace {
namespace encoder_test {

using demian::testing::TempDir;

Image Solid(int w, int h, uint8_t r, uint8_t g, uint8_t b) {
  Image im;
  im.width = w;
  im.height = h;
  im.rgb.resize(static_cast<size_t>(w) * h * 3);
  for (size_t i = 0; i < im.rgb.size(); i += 3) {
    im.rgb[i] = r;
    im.rgb[i + 1] = g;
    im.rgb[i + 2] = b;
  }
  return im;
}

TEST(Mp4Writer, WritesFramesAnIndependentDecoderReadsBack) {
  TempDir dir("enc");
  std::string path = dir / "out.mp4";
  const int w = 64, h = 48, fps = 10;
  auto writer = Mp4Writer::Open(path, w, h, fps);
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  // 10 red, 10 green, 10 blue frames.
  const uint8_t colors[3][3] = {{220, 30, 30}, {30, 200, 40}, {40, 40, 210}};
  for (int i = 0; i < 30; ++i) {
    const uint8_t* c = colors[i / 10];
    ASSERT_TRUE(writer->Write(Solid(w, h, c[0], c[1], c[2])).ok());
  }
  EXPECT_EQ(writer->frames(), 30);
  ASSERT_TRUE(writer->Close().ok());
  ASSERT_TRUE(writer->Close().ok());  // idempotent

  auto probe = demian::testing::Run({"ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
                    "stream=codec_name,width,height,r_frame_rate,nb_read_frames,pix_fmt", "-of",
                    "default=noprint_wrappers=1", path});
  ASSERT_EQ(probe.exit_code, 0) << probe.err;
  EXPECT_NE(probe.out.find("codec_name=" + writer->codec_name()), std::string::npos) << probe.out;
  if (HaveH264Encoder()) {
    EXPECT_NE(probe.out.find("codec_name=h264"), std::string::npos) << probe.out;
  }
  EXPECT_NE(probe.out.find("width=64"), std::string::npos) << probe.out;
  EXPECT_NE(probe.out.find("height=48"), std::string::npos) << probe.out;
  EXPECT_NE(probe.out.find("r_frame_rate=10/1"), std::string::npos) << probe.out;
  EXPECT_NE(probe.out.find("pix_fmt=yuv420p"), std::string::npos) << probe.out;
  EXPECT_NE(probe.out.find("nb_read_frames=30"), std::string::npos) << probe.out;

  // Decode all frames to raw RGB and compare the centre pixel of each with what was written.
  std::string raw = dir / "frames.rgb";
  auto dec = demian::testing::Run({"ffmpeg", "-v", "error", "-y", "-i", path, "-f", "rawvideo", "-pix_fmt", "rgb24", raw});
  ASSERT_EQ(dec.exit_code, 0) << dec.err;
  std::string bytes = demian::testing::ReadFile(raw);
  ASSERT_EQ(bytes.size(), static_cast<size_t>(30) * w * h * 3);
  for (int i = 0; i < 30; ++i) {
    const uint8_t* c = colors[i / 10];
    size_t at = (static_cast<size_t>(i) * w * h + (h / 2) * w + w / 2) * 3;
    for (int k = 0; k < 3; ++k) {
      int got = static_cast<uint8_t>(bytes[at + k]);
      EXPECT_NEAR(got, c[k], 12) << "frame " << i << " channel " << k;
    }
  }
}

TEST(Mp4Writer, RejectsBadSizesAndMismatchedFrames) {
  TempDir dir("enc");
  EXPECT_EQ(Mp4Writer::Open(dir / "a.mp4", 63, 48, 10).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Mp4Writer::Open(dir / "a.mp4", 64, 48, 0).status().code(), StatusCode::kInvalidArgument);
  auto missing_dir = Mp4Writer::Open(dir / "no/such/dir/a.mp4", 64, 48, 10);
  EXPECT_EQ(missing_dir.status().code(), StatusCode::kIo);
  EXPECT_NE(missing_dir.status().message().find("no/such/dir/a.mp4"), std::string::npos);

  auto writer = Mp4Writer::Open(dir / "b.mp4", 64, 48, 10);
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  EXPECT_EQ(writer->Write(Solid(32, 32, 1, 2, 3)).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(writer->Write(Solid(64, 48, 1, 2, 3)).ok());
  EXPECT_TRUE(writer->Close().ok());
}

}  // namespace encoder_test
}  // namespace
}  // namespace demian::video
