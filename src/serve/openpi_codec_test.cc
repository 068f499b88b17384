#include "serve/openpi_codec.h"

#include <gtest/gtest.h>

#include <string>

namespace demian::serve {
namespace {
namespace openpi_codec_test {

std::string Bytes(std::initializer_list<int> b) {
  std::string s;
  for (int x : b) s.push_back(static_cast<char>(x));
  return s;
}
std::string Text(const std::string& t) { return t; }

// np.array([[1, 2]], dtype=np.float32) as openpi's msgpack_numpy.packb writes it, worked out
// by hand: fixmap(4); bin8 keys; True; bin8 data (little-endian 1.0f, 2.0f); str "<f4"; [1, 2].
std::string HandFloat32_1x2() {
  return Bytes({0x84}) + Bytes({0xc4, 0x0b}) + Text("__ndarray__") + Bytes({0xc3}) +   //
         Bytes({0xc4, 0x04}) + Text("data") + Bytes({0xc4, 0x08, 0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0x40}) +
         Bytes({0xc4, 0x05}) + Text("dtype") + Bytes({0xa3}) + Text("<f4") +  //
         Bytes({0xc4, 0x05}) + Text("shape") + Bytes({0x92, 0x01, 0x02});
}

TEST(OpenpiCodec, PacksFloat32ArrayExactlyLikeOpenpi) {
  msgpack::sbuffer buf;
  Packer pk(buf);
  float values[2] = {1.0f, 2.0f};
  PackNdArray(pk, "<f4", {1, 2}, std::string_view(reinterpret_cast<const char*>(values), 8));
  EXPECT_EQ(std::string(buf.data(), buf.size()), HandFloat32_1x2());
}

TEST(OpenpiCodec, DecodesHandWrittenArrayWithBinKeys) {
  const std::string bytes = HandFloat32_1x2();  // the view returned below points into it
  auto a = DecodeNdArray(bytes);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->dtype, "<f4");
  EXPECT_EQ(a->shape, (std::vector<int64_t>{1, 2}));
  ASSERT_EQ(a->elements(), 2);
  EXPECT_EQ(NdArrayElement(*a, 0), 1.0);
  EXPECT_EQ(NdArrayElement(*a, 1), 2.0);
}

TEST(OpenpiCodec, DecodesArrayWithStrKeys) {
  // The same array written with str keys (older writers / raw=False round trips).
  std::string s = Bytes({0x84, 0xab}) + "__ndarray__" + Bytes({0xc3, 0xa4}) + "data" +
                  Bytes({0xc4, 0x08, 0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0x40}) + Bytes({0xa5}) + "dtype" +
                  Bytes({0xa3}) + "<f4" + Bytes({0xa5}) + "shape" + Bytes({0x91, 0x02});
  auto a = DecodeNdArray(s);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->shape, (std::vector<int64_t>{2}));
  EXPECT_EQ(NdArrayElement(*a, 1), 2.0);
}

TEST(OpenpiCodec, RejectsDataThatDoesNotMatchShape) {
  std::string s = HandFloat32_1x2();
  s[s.size() - 1] = 0x03;  // shape [1, 3] but 8 bytes of data
  auto a = DecodeNdArray(s);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(a.status().message().find("need 3 x 4"), std::string::npos) << a.status().message();
}

TEST(OpenpiCodec, RejectsUnsupportedDtype) {
  std::string s = HandFloat32_1x2();
  s.replace(s.find("<f4"), 3, "|O8");
  EXPECT_FALSE(DecodeNdArray(s).ok());
}

TEST(OpenpiCodec, ScanRejectsMalformedFrames) {
  EXPECT_FALSE(ScanMap("").ok());
  EXPECT_FALSE(ScanMap(Bytes({0x92, 0x01, 0x02})).ok());           // an array, not a map
  EXPECT_FALSE(ScanMap(Bytes({0x81, 0xa1})).ok());                 // truncated key
  EXPECT_FALSE(ScanMap(Bytes({0x81, 0xa1, 'a', 0xc1})).ok());      // reserved byte
  EXPECT_FALSE(ScanMap(Bytes({0x80, 0x00})).ok());                 // trailing byte
  EXPECT_FALSE(ScanMap(Bytes({0xdf, 0xff, 0xff, 0xff, 0xff})).ok());  // count beyond the bytes
  EXPECT_FALSE(ScanMap(Bytes({0x81, 0xa1, 'a', 0xc6, 0x7f, 0xff, 0xff, 0xff})).ok());  // bin32 length lie
  // 10,000 nested arrays: rejected by the depth limit, no stack overflow.
  std::string deep = Bytes({0x81, 0xa1, 'a'}) + std::string(10000, static_cast<char>(0x91)) + Bytes({0x00});
  auto r = ScanMap(deep);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("nests deeper"), std::string::npos);
  EXPECT_TRUE(ScanMap(Bytes({0x80})).ok());
}

TEST(OpenpiCodec, ScansEntriesWithSpans) {
  std::string frame = Bytes({0x82, 0xa1, 'a', 0x01, 0xc4, 0x01, 'b', 0x92, 0xc2, 0xc0});
  auto e = ScanMap(frame);
  ASSERT_TRUE(e.ok());
  ASSERT_EQ(e->size(), 2u);
  EXPECT_EQ(*(*e)[0].key_text, "a");
  EXPECT_EQ((*e)[0].value.In(frame), Bytes({0x01}));
  EXPECT_EQ(*(*e)[1].key_text, "b");  // a bin key
  EXPECT_EQ((*e)[1].value.In(frame), Bytes({0x92, 0xc2, 0xc0}));
  EXPECT_EQ(FindKey(frame, *e, "b"), 1);
  EXPECT_EQ(FindKey(frame, *e, "c"), -1);
}

TEST(OpenpiCodec, DecodesScalarsAndNumpyScalars) {
  EXPECT_EQ(*DecodeScalar(Bytes({0xc3})), 1.0);
  EXPECT_EQ(*DecodeScalar(Bytes({0xff})), -1.0);
  EXPECT_EQ(*DecodeScalar(Bytes({0xd1, 0xff, 0x38})), -200.0);
  msgpack::sbuffer buf;
  Packer pk(buf);
  PackNpFloat64(pk, 0.75);
  EXPECT_EQ(*DecodeScalar(std::string(buf.data(), buf.size())), 0.75);
  // An ndarray done-flag: its maximum.
  EXPECT_EQ(*DecodeScalar(HandFloat32_1x2()), 2.0);
  EXPECT_FALSE(DecodeScalar(Bytes({0xa1, 'x'})).ok());
  EXPECT_FALSE(DecodeScalar(Bytes({0xc0})).ok());
}

TEST(OpenpiCodec, ImagesFromHwcAndChw) {
  // 1x2 image: pixel (0,0) = 1,2,3; pixel (1,0) = 4,5,6.
  std::string hwc = Bytes({1, 2, 3, 4, 5, 6});
  NdArrayView a{"|u1", {1, 2, 3}, hwc};
  auto img = ImageFromNdArray(a);
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(img->width, 2);
  EXPECT_EQ(img->height, 1);
  EXPECT_EQ(img->rgb, (std::vector<uint8_t>{1, 2, 3, 4, 5, 6}));
  std::string chw = Bytes({1, 4, 2, 5, 3, 6});  // planes R, G, B
  auto img2 = ImageFromNdArray(NdArrayView{"|u1", {3, 1, 2}, chw});
  ASSERT_TRUE(img2.ok());
  EXPECT_EQ(img2->rgb, img->rgb);
  EXPECT_FALSE(ImageFromNdArray(NdArrayView{"<f4", {1, 2, 3}, std::string(24, '\0')}).ok());
  EXPECT_FALSE(ImageFromNdArray(NdArrayView{"|u1", {2, 3}, hwc}).ok());
}

std::string Observation(bool with_reset, int extra_keys = 0) {
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(3 + (with_reset ? 1 : 0) + extra_keys);
  PackStr(pk, "observation/state");
  float st[2] = {0.5f, -1.0f};
  PackNdArray(pk, "<f4", {2}, std::string_view(reinterpret_cast<const char*>(st), 8));
  PackStr(pk, "prompt");
  PackStr(pk, "pick up the cube");
  if (with_reset) {
    PackStr(pk, "demian/reset");
    pk.pack_true();
  }
  PackStr(pk, "unknown");
  pk.pack_array(3);
  pk.pack(1);
  pk.pack_nil();
  pk.pack_map(1);
  pk.pack(7);
  pk.pack_double(2.5);
  for (int i = 0; i < extra_keys; ++i) {
    PackStr(pk, "k" + std::to_string(i));
    pk.pack(i);
  }
  return std::string(buf.data(), buf.size());
}

TEST(OpenpiCodec, SpliceReplacesOnlyThePromptAndDropsReset) {
  std::string frame = Observation(/*with_reset=*/true);
  auto r = ParseRequest(frame);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->prompt, "pick up the cube");
  EXPECT_TRUE(r->reset);
  SplicedFrame out = SpliceRequest(frame, *r, std::string("pick up the cube The gripper moves down."));
  std::string bytes = out.Flatten();
  auto e = ScanMap(bytes);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  ASSERT_EQ(e->size(), 3u);
  // Unchanged entries are byte-identical; the prompt is the new one; the reset key is gone.
  EXPECT_EQ((*e)[0].value.In(bytes), r->entries[0].value.In(frame));
  EXPECT_EQ(*DecodeStr((*e)[1].value.In(bytes)), "pick up the cube The gripper moves down.");
  EXPECT_EQ(*(*e)[2].key_text, "unknown");
  EXPECT_EQ((*e)[2].value.In(bytes), r->entries[3].value.In(frame));
  // msgpack-cxx agrees it is a well-formed 3-entry map.
  auto handle = msgpack::unpack(bytes.data(), bytes.size());
  EXPECT_EQ(handle.get().type, msgpack::type::MAP);
  EXPECT_EQ(handle.get().via.map.size, 3u);
}

TEST(OpenpiCodec, SpliceWithoutChangesIsTheOriginalFrame) {
  std::string frame = Observation(false);
  auto r = ParseRequest(frame);
  ASSERT_TRUE(r.ok());
  SplicedFrame out = SpliceRequest(frame, *r, std::nullopt);
  ASSERT_EQ(out.pieces().size(), 1u);
  EXPECT_EQ(out.pieces()[0].data(), frame.data());  // no copy
  EXPECT_EQ(out.Flatten(), frame);
}

TEST(OpenpiCodec, SpliceGrowsTheMapHeaderWhenAddingAPrompt) {
  // 15 entries without a prompt: adding one needs a map16 header.
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(15);
  for (int i = 0; i < 15; ++i) {
    PackStr(pk, "k" + std::to_string(i));
    pk.pack(i);
  }
  std::string frame(buf.data(), buf.size());
  auto r = ParseRequest(frame);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->prompt_index, -1);
  std::string bytes = SpliceRequest(frame, *r, std::string("task")).Flatten();
  EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0xde);
  auto e = ScanMap(bytes);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  ASSERT_EQ(e->size(), 16u);
  EXPECT_EQ(*DecodeStr((*e)[15].value.In(bytes)), "task");
}

TEST(OpenpiCodec, ParseRequestRejectsWrongTypes) {
  std::string frame = Bytes({0x81, 0xa6}) + "prompt" + Bytes({0x05});
  auto r = ParseRequest(frame);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("\"prompt\" must be a str"), std::string::npos);
  std::string reset = Bytes({0x81, 0xac}) + "demian/reset" + Bytes({0xa1, 'y'});
  EXPECT_FALSE(ParseRequest(reset).ok());
}

TEST(OpenpiCodec, EncodesMapHeaders) {
  EXPECT_EQ(EncodeMapHeader(3), Bytes({0x83}));
  EXPECT_EQ(EncodeMapHeader(16), Bytes({0xde, 0x00, 0x10}));
  EXPECT_EQ(EncodeMapHeader(70000), Bytes({0xdf, 0x00, 0x01, 0x11, 0x70}));
  EXPECT_EQ(EncodeStr("ab"), Bytes({0xa2, 'a', 'b'}));
}

}  // namespace openpi_codec_test
}  // namespace
}  // namespace demian::serve
