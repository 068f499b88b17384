// frames_test.cc — frame sampling against an independent reference: the ffmpeg command line
// decoding the whole stream and selecting frame n (`select=eq(n\,K)`), on the gr00t fixture
// (h264 with B-frames, keyframes only at frames 0 and 250) and on files made here with the ffmpeg
// CLI (a LeRobot v3.0-style concatenation of episodes, mpeg4, AV1), plus the error cases and the
// JPEG/PNG codecs.
//
// Tolerance: with the default conversion our RGB equals ffmpeg's given the same swscale flags
// (pixel-exact); Conversion::kFfmpegDefault equals plain `ffmpeg -pix_fmt rgb24` (pixel-exact);
// the default conversion against plain ffmpeg stays within max 40 / mean 1.5 levels.
#include "video/frames.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>

#include "testing/testing.h"
#include "video/ffmpeg_loader.h"
#include "video/reader.h"

namespace demian::video {
namespace {
namespace frames_test {

using ::demian::testing::TempDir;
// Not `Run`: inside a TEST body that name is ::testing::Test::Run.
testing::RunResult Exec(const std::vector<std::string>& argv) { return ::demian::testing::Run(argv); }

constexpr char kAccurateFlags[] = "bicubic+accurate_rnd+bitexact+full_chroma_int+full_chroma_inp";
constexpr char kEgoView[] = "lerobot/gr00t_pick_v20";

bool HaveFfmpeg() { return Exec({"ffmpeg", "-version"}).exit_code == 0; }

#define FFMPEG_OR_SKIP() \
  if (!HaveFfmpeg()) GTEST_SKIP() << "the ffmpeg command line is not installed"

std::string EgoViewPath(const std::string& root, int episode) {
  char name[64];
  std::snprintf(name, sizeof(name), "episode_%06d.mp4", episode);
  return root + "/videos/chunk-000/observation.images.ego_view/" + name;
}

// Frames `ns` of `path` as the ffmpeg CLI decodes them (whole stream, the n-th frame
// presented), keyed by n; one ffmpeg run for all of them.
std::map<int64_t, std::string> References(const std::string& path, std::vector<int64_t> ns,
                                          const std::string& sws_flags = kAccurateFlags,
                                          const std::string& extra_filter = "") {
  std::sort(ns.begin(), ns.end());
  ns.erase(std::unique(ns.begin(), ns.end()), ns.end());
  std::string select;
  for (int64_t n : ns) select += (select.empty() ? "" : "+") + std::string("eq(n\\,") + std::to_string(n) + ")";
  std::vector<std::string> argv = {"ffmpeg", "-v", "error", "-nostdin", "-i", path};
  if (!sws_flags.empty()) argv.insert(argv.end(), {"-sws_flags", sws_flags});
  argv.insert(argv.end(), {"-vf", "select=" + select + extra_filter, "-vsync", "0", "-f", "rawvideo",
                           "-pix_fmt", "rgb24", "-"});
  auto r = Exec(argv);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::map<int64_t, std::string> out;
  if (ns.empty() || r.out.size() % ns.size() != 0) {
    ADD_FAILURE() << "ffmpeg returned " << r.out.size() << " bytes for " << ns.size() << " frames of " << path;
    return out;
  }
  size_t frame_bytes = r.out.size() / ns.size();
  for (size_t k = 0; k < ns.size(); ++k) out[ns[k]] = r.out.substr(k * frame_bytes, frame_bytes);
  return out;
}

std::string Reference(const std::string& path, int64_t n, const std::string& sws_flags = kAccurateFlags,
                      const std::string& extra_filter = "") {
  return References(path, {n}, sws_flags, extra_filter)[n];
}

struct Diff {
  int max = 0;
  double mean = 0;
};
Diff Compare(const Image& img, const std::string& ref) {
  Diff d;
  EXPECT_EQ(img.rgb.size(), ref.size());
  if (img.rgb.size() != ref.size() || ref.empty()) return {999, 999};
  double sum = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    int v = std::abs(int{img.rgb[i]} - int{static_cast<uint8_t>(ref[i])});
    d.max = std::max(d.max, v);
    sum += v;
  }
  d.mean = sum / ref.size();
  return d;
}

void Ffmpeg(std::vector<std::string> args) {
  std::vector<std::string> argv = {"ffmpeg", "-v", "error", "-nostdin", "-y"};
  argv.insert(argv.end(), args.begin(), args.end());
  auto r = Exec(argv);
  ASSERT_EQ(r.exit_code, 0) << r.err;
}

bool HaveEncoder(const std::string& name) {
  auto r = Exec({"ffmpeg", "-hide_banner", "-encoders"});
  return r.exit_code == 0 && r.out.find(" " + name + " ") != std::string::npos;
}

// A 64x64 flat frame whose colour encodes its global number N: what "which frame is this" is
// checked against, independently of any decoder's frame numbering.
std::string CodedColourSource(int64_t first, int fps) {
  std::string n = "(N+" + std::to_string(first) + ")";
  return "nullsrc=s=64x64:r=" + std::to_string(fps) + ",geq=r='mod(" + n + "*37\\,256)':g='mod(" + n +
         "*91\\,256)':b='mod(" + n + "*13\\,256)'";
}

int64_t ClassifyCodedColour(const Image& img, int64_t candidates) {
  double mean[3] = {0, 0, 0};
  for (size_t i = 0; i < img.rgb.size(); ++i) mean[i % 3] += img.rgb[i];
  for (double& m : mean) m /= img.rgb.size() / 3.0;
  int64_t best = -1;
  double best_d = 1e300;
  for (int64_t n = 0; n < candidates; ++n) {
    double c[3] = {double((n * 37) % 256), double((n * 91) % 256), double((n * 13) % 256)};
    double d = 0;
    for (int k = 0; k < 3; ++k) d += (c[k] - mean[k]) * (c[k] - mean[k]);
    if (d < best_d) best_d = d, best = n;
  }
  return best;
}

// --- UniformIndices -------------------------------------------------------------------------

// FFmpeg is loaded on first use (ffmpeg_loader.h): a command that reads no video never maps
// its ~130 libraries, and the in-process loader finds them.
TEST(Ffmpeg, IsLoadedOnlyWhenAVideoIsRead) {
  auto r = Exec({"env", "LD_DEBUG=libs", ::demian::testing::DemianBin(), "--help"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_NE(r.err.find("libduckdb"), std::string::npos) << "LD_DEBUG=libs printed no library loads";
  EXPECT_EQ(r.err.find("libavcodec"), std::string::npos);
  EXPECT_EQ(r.err.find("libavformat"), std::string::npos);
  Status s = FfmpegStatus();
  EXPECT_TRUE(s.ok()) << s.ToString();
}

TEST(UniformIndices, CentresOfEqualBins) {
  EXPECT_EQ(UniformIndices(0, 416, 10), (std::vector<int64_t>{20, 62, 104, 145, 187, 228, 270, 312, 353, 395}));
  EXPECT_EQ(UniformIndices(0, 10, 1), (std::vector<int64_t>{5}));
  EXPECT_EQ(UniformIndices(100, 110, 5), (std::vector<int64_t>{101, 103, 105, 107, 109}));
  EXPECT_EQ(UniformIndices(5, 8, 10), (std::vector<int64_t>{5, 6, 7}));  // deduplicated
  EXPECT_TRUE(UniformIndices(3, 3, 5).empty());
  EXPECT_TRUE(UniformIndices(0, 10, 0).empty());
  EXPECT_TRUE(UniformIndices(10, 0, 3).empty());
  auto big = UniformIndices(0, int64_t{1} << 60, 4);
  ASSERT_EQ(big.size(), 4u);
  EXPECT_EQ(big[0], int64_t{1} << 57);
}

// --- the fixture: h264, B-frames, keyframes at 0 and 250 only --------------------------------

TEST(VideoReader, FixtureFramesEqualFfmpegAcrossKeyframeAndBFrames) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  FFMPEG_OR_SKIP();
  std::string path = EgoViewPath(root, 0);
  auto reader = VideoReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  EXPECT_EQ((*reader)->info().codec, "h264");
  EXPECT_EQ((*reader)->info().frames, 416);
  // Out of order and with a duplicate: served in one ascending pass, returned as asked.
  std::vector<int64_t> indices = {251, 0, 1, 2, 3, 4, 249, 248, 250, 252, 100, 300, 415, 2};
  auto frames = (*reader)->Frames(indices);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  ASSERT_EQ(frames->size(), indices.size());
  auto refs = References(path, indices);
  for (size_t k = 0; k < indices.size(); ++k) {
    Diff d = Compare((*frames)[k], refs[indices[k]]);
    EXPECT_EQ(d.max, 0) << "frame " << indices[k] << " mean diff " << d.mean;
  }
  // One pass over frames 0..249 from the first keyframe and 250..415 from the second, in which
  // the pictures no other picture references and that are not near a wanted frame are skipped
  // (the exact comparison above shows the wanted ones are unaffected).
  EXPECT_EQ((*reader)->stats().packets, 416);
  EXPECT_LT((*reader)->stats().frames_decoded, 416);
  EXPECT_GE((*reader)->stats().frames_decoded, static_cast<int64_t>(indices.size()) - 1);
  EXPECT_EQ((*reader)->stats().seeks, 1);
}

TEST(VideoReader, ConversionMatchesPlainFfmpegCli) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  FFMPEG_OR_SKIP();
  std::string path = EgoViewPath(root, 2);
  ReaderOptions fast;
  fast.conversion = Conversion::kFfmpegDefault;
  auto plain_reader = VideoReader::Open(path, fast);
  auto accurate_reader = VideoReader::Open(path);
  ASSERT_TRUE(plain_reader.ok() && accurate_reader.ok());
  auto plains = References(path, {0, 137, 469}, "");
  for (int64_t n : {0, 137, 469}) {
    const std::string& plain = plains[n];
    auto a = (*plain_reader)->FrameAt(n);
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    EXPECT_EQ(Compare(*a, plain).max, 0) << "frame " << n;
    auto b = (*accurate_reader)->FrameAt(n);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    Diff d = Compare(*b, plain);
    EXPECT_LE(d.max, 40) << "frame " << n;
    EXPECT_LT(d.mean, 1.5) << "frame " << n;
  }
}

TEST(VideoReader, SeeksToTheKeyframeInsteadOfDecodingTheWholeFile) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  std::string path = EgoViewPath(root, 0);
  auto reader = VideoReader::Open(path);
  ASSERT_TRUE(reader.ok());
  ASSERT_TRUE((*reader)->FrameAt(5).ok());
  EXPECT_LE((*reader)->stats().frames_decoded, 6 + 3);
  // Frame 260 is 10 frames after the second keyframe: no decoding of frames 6..249.
  int64_t before = (*reader)->stats().frames_decoded;
  ASSERT_TRUE((*reader)->FrameAt(260).ok());
  EXPECT_LE((*reader)->stats().frames_decoded - before, 11 + 3);
  EXPECT_EQ((*reader)->stats().seeks, 2);
  // Going backwards seeks again and still gives the right frame.
  auto again = (*reader)->FrameAt(5);
  auto fresh = VideoReader::Open(path);
  ASSERT_TRUE(again.ok() && fresh.ok());
  auto expected = (*fresh)->FrameAt(5);
  ASSERT_TRUE(expected.ok());
  EXPECT_EQ(again->rgb, expected->rgb);
}

TEST(SampleFrames, EveryFixtureEpisodeMatchesFfmpeg) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  FFMPEG_OR_SKIP();
  const int64_t lengths[] = {416, 470, 470, 412, 328};
  for (int e = 0; e < 5; ++e) {
    dataset::VideoSource src;
    src.camera = "observation.images.ego_view";
    src.path = EgoViewPath(root, e);
    src.frames = lengths[e];
    src.fps = 20;
    auto indices = UniformIndices(0, src.frames, 10);
    auto frames = SampleFrames(src, indices);
    ASSERT_TRUE(frames.ok()) << frames.status().ToString();
    ASSERT_EQ(frames->size(), 10u);
    auto refs = References(src.path, indices);
    for (size_t k = 0; k < indices.size(); ++k) {
      EXPECT_EQ(Compare((*frames)[k], refs[indices[k]]).max, 0)
          << "episode " << e << " frame " << indices[k];
    }
  }
}

TEST(SampleFrames, ResizeMatchesFfmpegScale) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  FFMPEG_OR_SKIP();
  dataset::VideoSource src;
  src.path = EgoViewPath(root, 1);
  src.frames = 470;
  src.fps = 20;
  auto small = SampleFrames(src, {7, 300}, {128, 96});
  ASSERT_TRUE(small.ok()) << small.status().ToString();
  EXPECT_EQ((*small)[0].width, 128);
  EXPECT_EQ((*small)[0].height, 96);
  std::string ref = Reference(src.path, 300, "", ",scale=128:96:flags=area+bitexact+accurate_rnd+full_chroma_int+full_chroma_inp");
  Diff d = Compare((*small)[1], ref);
  EXPECT_LE(d.max, 2);
  EXPECT_LT(d.mean, 0.1);
  auto keep_aspect = SampleFrames(src, {7}, {100, 0});
  ASSERT_TRUE(keep_aspect.ok());
  EXPECT_EQ((*keep_aspect)[0].height, 100);
  auto large = SampleFrames(src, {7}, {300, 300});
  ASSERT_TRUE(large.ok());
  EXPECT_EQ((*large)[0].rgb.size(), 300u * 300 * 3);
}

// --- LeRobot v3.0: many episodes in one file, frame i at from_timestamp + i / fps ------------

TEST(SampleEpisode, ConcatenatedEpisodesPickFramesByFromTimestamp) {
  FFMPEG_OR_SKIP();
  if (!HaveEncoder("libx264")) GTEST_SKIP() << "ffmpeg has no libx264 encoder";
  TempDir dir("v3video");
  const int fps = 30;
  const std::vector<int64_t> lengths = {45, 31, 52};
  std::string list;
  int64_t first = 0;
  std::vector<int64_t> starts;
  for (size_t e = 0; e < lengths.size(); ++e) {
    std::string seg = dir / ("episode_" + std::to_string(e) + ".mp4");
    // Keyframes every 20 frames and forced B-frames (scenecut off: every frame is a new colour).
    Ffmpeg({"-f", "lavfi", "-i", CodedColourSource(first, fps), "-frames:v", std::to_string(lengths[e]), "-c:v",
            "libx264", "-pix_fmt", "yuv420p", "-crf", "8", "-g", "20", "-x264-params",
            "scenecut=0:b-adapt=0:bframes=3", seg});
    list += "file '" + seg + "'\n";
    starts.push_back(first);
    first += lengths[e];
  }
  testing::WriteFile(dir / "list.txt", list);
  std::string all = dir / "file-000.mp4";
  Ffmpeg({"-f", "concat", "-safe", "0", "-i", dir / "list.txt", "-c", "copy", all});

  for (size_t e = 0; e < lengths.size(); ++e) {
    dataset::VideoSource src;
    src.path = all;
    src.frames = lengths[e];
    src.fps = fps;
    src.from_timestamp = static_cast<double>(starts[e]) / fps;
    // Two "segments" of the episode, sharing a boundary frame.
    int64_t mid = lengths[e] / 2;
    std::vector<std::vector<int64_t>> per_segment = {UniformIndices(0, mid + 1, 5), UniformIndices(mid, lengths[e], 5)};
    per_segment[1].push_back(lengths[e] - 1);
    per_segment[0].insert(per_segment[0].begin(), 0);
    auto frames = SampleEpisode(src, per_segment);
    ASSERT_TRUE(frames.ok()) << frames.status().ToString();
    std::vector<int64_t> globals;
    for (const auto& list : per_segment)
      for (int64_t i : list) globals.push_back(starts[e] + i);
    auto refs = References(all, globals);
    ASSERT_EQ(frames->size(), 2u);
    for (size_t s = 0; s < 2; ++s) {
      ASSERT_EQ((*frames)[s].size(), per_segment[s].size());
      for (size_t k = 0; k < per_segment[s].size(); ++k) {
        int64_t global = starts[e] + per_segment[s][k];
        EXPECT_EQ(ClassifyCodedColour((*frames)[s][k], first), global) << "episode " << e << " frame " << per_segment[s][k];
        EXPECT_EQ(Compare((*frames)[s][k], refs[global]).max, 0) << "episode " << e << " frame " << per_segment[s][k];
      }
    }
    // The same frames asked one segment at a time.
    auto alone = SampleFrames(src, per_segment[1]);
    ASSERT_TRUE(alone.ok());
    for (size_t k = 0; k < alone->size(); ++k) EXPECT_EQ((*alone)[k].rgb, (*frames)[1][k].rgb);
  }
  // Past the episode's end is the caller's error, not the next episode's frame.
  dataset::VideoSource src;
  src.path = all;
  src.frames = lengths[0];
  src.fps = fps;
  auto past = SampleFrames(src, {lengths[0]});
  ASSERT_FALSE(past.ok());
  EXPECT_EQ(past.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(past.status().message().find(all), std::string::npos);
}

// --- other codecs -----------------------------------------------------------------------------

void CheckCodec(const std::string& encoder, std::vector<std::string> encoder_args, const std::string& codec) {
  TempDir dir("codec");
  std::string path = dir / (encoder + ".mp4");
  std::vector<std::string> args = {"-f", "lavfi", "-i", "testsrc2=s=96x64:r=25", "-frames:v", "40", "-c:v", encoder};
  args.insert(args.end(), encoder_args.begin(), encoder_args.end());
  args.insert(args.end(), {"-pix_fmt", "yuv420p", path});
  Ffmpeg(args);
  auto reader = VideoReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  EXPECT_EQ((*reader)->info().codec, codec);
  std::vector<int64_t> indices = {0, 1, 13, 14, 26, 39};
  auto frames = (*reader)->Frames(indices);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  auto refs = References(path, indices);
  for (size_t k = 0; k < indices.size(); ++k)
    EXPECT_EQ(Compare((*frames)[k], refs[indices[k]]).max, 0) << codec << " frame " << indices[k];
  auto past = (*reader)->FrameAt(40);
  ASSERT_FALSE(past.ok());
  EXPECT_EQ(past.status().code(), StatusCode::kCorrupt);
}

TEST(VideoReader, Mpeg4WithBFramesEqualsFfmpeg) {
  FFMPEG_OR_SKIP();
  CheckCodec("mpeg4", {"-bf", "2", "-g", "12", "-q:v", "4"}, "mpeg4");
}

TEST(VideoReader, Av1EqualsFfmpeg) {
  FFMPEG_OR_SKIP();
  if (HaveEncoder("libaom-av1")) {
    CheckCodec("libaom-av1", {"-cpu-used", "8", "-g", "12"}, "av1");
  } else if (HaveEncoder("libsvtav1")) {
    CheckCodec("libsvtav1", {"-preset", "12", "-g", "12"}, "av1");
  } else {
    GTEST_SKIP() << "ffmpeg has no AV1 encoder (libaom-av1 or libsvtav1) to make a test file";
  }
}

// --- bad input ------------------------------------------------------------------------------

TEST(VideoReader, BadFilesGiveErrorsNamingTheFile) {
  TempDir dir("bad");
  auto missing = VideoReader::Open(dir / "nope.mp4");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("nope.mp4"), std::string::npos);

  testing::WriteFile(dir / "garbage.mp4", std::string(5000, 'x'));
  auto garbage = VideoReader::Open(dir / "garbage.mp4");
  ASSERT_FALSE(garbage.ok());
  EXPECT_EQ(garbage.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(garbage.status().message().find("garbage.mp4"), std::string::npos);

  testing::WriteFile(dir / "empty.mp4", "");
  auto empty = VideoReader::Open(dir / "empty.mp4");
  ASSERT_FALSE(empty.ok());
  EXPECT_EQ(empty.status().code(), StatusCode::kCorrupt);

  dataset::VideoSource src;
  src.path = dir / "nope.mp4";
  src.frames = 10;
  auto via_sample = SampleFrames(src, {1});
  ASSERT_FALSE(via_sample.ok());
  EXPECT_EQ(via_sample.status().code(), StatusCode::kNotFound);
  auto negative = SampleFrames(src, {-1});
  EXPECT_EQ(negative.status().code(), StatusCode::kInvalidArgument);
}

TEST(VideoReader, TruncatedFilesGiveErrorsNotCrashes) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  FFMPEG_OR_SKIP();
  TempDir dir("trunc");
  std::string bytes = testing::ReadFile(EgoViewPath(root, 0));
  ASSERT_GT(bytes.size(), 600000u);
  // The fixture keeps its index (moov) at the end: cut, it cannot be opened at all.
  testing::WriteFile(dir / "cut.mp4", bytes.substr(0, bytes.size() / 2));
  auto cut = VideoReader::Open(dir / "cut.mp4");
  ASSERT_FALSE(cut.ok());
  EXPECT_EQ(cut.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(cut.status().message().find("cut.mp4"), std::string::npos);
  // With the index first (faststart), the start still decodes and the lost tail is an error.
  Ffmpeg({"-i", EgoViewPath(root, 0), "-c", "copy", "-movflags", "+faststart", dir / "fast.mp4"});
  std::string fast = testing::ReadFile(dir / "fast.mp4");
  testing::WriteFile(dir / "fastcut.mp4", fast.substr(0, fast.size() / 2));
  auto reader = VideoReader::Open(dir / "fastcut.mp4");
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  auto early = (*reader)->FrameAt(10);
  ASSERT_TRUE(early.ok()) << early.status().ToString();
  EXPECT_EQ(Compare(*early, Reference(EgoViewPath(root, 0), 10)).max, 0);
  auto late = (*reader)->Frames({20, 400});
  ASSERT_FALSE(late.ok());
  EXPECT_EQ(late.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(late.status().message().find("fastcut.mp4"), std::string::npos);
  // Random corruption in the middle of the data: whatever the decoder makes of it, no crash.
  std::string mangled = fast;
  for (size_t i = mangled.size() / 3; i < mangled.size() / 3 + 4000; i += 7) mangled[i] = static_cast<char>(i * 31);
  testing::WriteFile(dir / "mangled.mp4", mangled);
  auto m = VideoReader::Open(dir / "mangled.mp4");
  if (m.ok()) {
    auto r = (*m)->Frames(UniformIndices(0, 416, 10));
    if (!r.ok()) {
      EXPECT_NE(r.status().message().find("mangled.mp4"), std::string::npos);
    }
  }
}

// --- sources with their own decoder -----------------------------------------------------------

TEST(SampleFrames, UsesTheSourceDecoderWhenSet) {
  dataset::VideoSource src;
  src.camera = "agentview";
  src.frames = 5;
  std::vector<int64_t> calls;
  src.decode = [&calls](int64_t i) -> Result<Image> {
    calls.push_back(i);
    if (i == 4) return Status::Corrupt("demo_0/obs/agentview: bad chunk");
    Image img;
    img.width = 4;
    img.height = 2;
    img.rgb.assign(4 * 2 * 3, static_cast<uint8_t>(10 * i));
    return img;
  };
  auto frames = SampleFrames(src, {3, 1, 3});
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  EXPECT_EQ(calls, (std::vector<int64_t>{3, 1}));
  EXPECT_EQ((*frames)[0].rgb[0], 30);
  EXPECT_EQ((*frames)[1].rgb[0], 10);
  auto resized = SampleFrames(src, {2}, {2, 1});
  ASSERT_TRUE(resized.ok());
  EXPECT_EQ((*resized)[0].rgb, std::vector<uint8_t>(2 * 1 * 3, 20));
  auto bad = SampleFrames(src, {4});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("bad chunk"), std::string::npos);
  EXPECT_EQ(SampleFrames(src, {5}).status().code(), StatusCode::kInvalidArgument);
}

// --- JPEG / PNG -------------------------------------------------------------------------------

Image Gradient(int w, int h) {
  Image img;
  img.width = w;
  img.height = h;
  img.rgb.resize(static_cast<size_t>(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t* p = img.rgb.data() + (static_cast<size_t>(y) * w + x) * 3;
      p[0] = static_cast<uint8_t>(x * 255 / std::max(1, w - 1));
      p[1] = static_cast<uint8_t>(y * 255 / std::max(1, h - 1));
      p[2] = static_cast<uint8_t>((x + y) % 256);
    }
  return img;
}

TEST(Jpeg, RoundTripIsClose) {
  Image img = Gradient(64, 48);
  auto jpeg = EncodeJpeg(img, 95);
  ASSERT_TRUE(jpeg.ok()) << jpeg.status().ToString();
  ASSERT_GT(jpeg->size(), 4u);
  EXPECT_EQ(static_cast<uint8_t>((*jpeg)[0]), 0xFF);
  EXPECT_EQ(static_cast<uint8_t>((*jpeg)[1]), 0xD8);
  auto back = DecodeJpeg(jpeg->data(), jpeg->size());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->width, 64);
  ASSERT_EQ(back->height, 48);
  Diff d = Compare(*back, std::string(img.rgb.begin(), img.rgb.end()));
  EXPECT_LT(d.mean, 3.0);
  auto low = EncodeJpeg(img, 10);
  ASSERT_TRUE(low.ok());
  EXPECT_LT(low->size(), jpeg->size());

  EXPECT_EQ(EncodeJpeg(img, 0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeJpeg(Image{}, 90).status().code(), StatusCode::kInvalidArgument);
  std::string garbage = "\xFF\xD8 not really a jpeg";
  EXPECT_EQ(DecodeJpeg(garbage.data(), garbage.size()).status().code(), StatusCode::kCorrupt);
  EXPECT_EQ(DecodeJpeg(jpeg->data(), 0).status().code(), StatusCode::kCorrupt);
  auto truncated = DecodeJpeg(jpeg->data(), jpeg->size() / 3);  // libjpeg-turbo pads; must not crash
  if (truncated.ok()) {
    EXPECT_EQ(truncated->width, 64);
  }
}

TEST(Png, LosslessAndReadableByFfmpeg) {
  FFMPEG_OR_SKIP();
  TempDir dir("png");
  Image img = Gradient(33, 17);  // odd sizes on purpose
  auto png = EncodePng(img);
  ASSERT_TRUE(png.ok()) << png.status().ToString();
  auto back = DecodePng(png->data(), png->size());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->rgb, img.rgb);
  testing::WriteFile(dir / "f.png", *png);
  auto probe = Exec({"ffprobe", "-v", "error", "-show_entries", "stream=codec_name,width,height,pix_fmt", "-of",
                    "compact=p=0:nk=1", dir / "f.png"});
  ASSERT_EQ(probe.exit_code, 0) << probe.err;
  EXPECT_EQ(probe.out, "png|33|17|rgb24\n");
  auto raw = Exec({"ffmpeg", "-v", "error", "-nostdin", "-i", dir / "f.png", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"});
  ASSERT_EQ(raw.exit_code, 0) << raw.err;
  EXPECT_EQ(raw.out, std::string(img.rgb.begin(), img.rgb.end()));
  EXPECT_EQ(DecodePng(png->data(), png->size() / 2).status().code(), StatusCode::kCorrupt);
  EXPECT_EQ(DecodePng("abc", 3).status().code(), StatusCode::kCorrupt);
}

// --- `demian frames`, run as a user does -----------------------------------------------------

TEST(FramesCommand, WritesPngsEqualToFfmpegFrames) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  FFMPEG_OR_SKIP();
  TempDir dir("framescli");
  auto r = testing::RunDemian({"frames", root, "--episode", "3", "--count", "4", "--out", dir / "out"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto indices = UniformIndices(0, 412, 4);  // episode 3 has 412 frames
  std::string listed;
  for (int64_t i : indices) listed += (dir.path() / "out" / ("frame_" + std::to_string(i) + ".png")).string() + "\n";
  EXPECT_EQ(r.out, listed);
  auto refs = References(EgoViewPath(root, 3), indices);
  for (int64_t i : indices) {
    std::string png = testing::ReadFile(dir / ("out/frame_" + std::to_string(i) + ".png"));
    auto img = DecodePng(png.data(), png.size());
    ASSERT_TRUE(img.ok()) << img.status().ToString();
    EXPECT_EQ(Compare(*img, refs[i]).max, 0) << "frame " << i;
  }
  auto sized = testing::RunDemian({"frames", root, "--episode", "0", "--camera", "observation.images.ego_view",
                                   "--index", "250,3", "--size", "64x48", "--out", dir / "sized"});
  ASSERT_EQ(sized.exit_code, 0) << sized.err;
  std::string png = testing::ReadFile(dir / "sized/frame_250.png");
  auto img = DecodePng(png.data(), png.size());
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(img->width, 64);
  EXPECT_EQ(img->height, 48);
  EXPECT_TRUE(std::filesystem::exists(dir / "sized/frame_3.png"));
}

TEST(FramesCommand, BadRequestsFailWithOneLine) {
  DEMIAN_FIXTURE_OR_SKIP(root, kEgoView);
  TempDir dir("framesbad");
  auto check = [&](std::vector<std::string> args, int code, const std::string& mentions) {
    auto r = testing::RunDemian(args);
    if (code < 0) {
      EXPECT_GT(r.exit_code, 0) << r.err;  // the dataset reader decides usage vs runtime error
    } else {
      EXPECT_EQ(r.exit_code, code) << r.err;
    }
    EXPECT_NE(r.err.find(mentions), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty());
  };
  check({"frames", root, "--episode", "0", "--index", "416", "--out", dir / "o"}, 2, "out of range");
  check({"frames", root, "--episode", "0", "--index", "1,x", "--out", dir / "o"}, 2, "'x'");
  check({"frames", root, "--episode", "0", "--size", "64", "--out", dir / "o"}, 2, "WxH");
  check({"frames", root, "--episode", "99", "--out", dir / "o"}, 1, "99");
  check({"frames", root, "--episode", "0", "--camera", "observation.images.egoview", "--out", dir / "o"}, 1,
        "egoview");
  check({"frames", dir / "nowhere", "--episode", "0", "--out", dir / "o"}, -1, "nowhere");
  check({"frames", root, "--episode", "0", "--count", "3", "--index", "1", "--out", dir / "o"}, 2, "");
}

}  // namespace frames_test
}  // namespace
}  // namespace demian::video
