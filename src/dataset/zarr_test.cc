// zarr_test.cc — the Zarr v3 reader against hand-computed bytes and against malformed input.

#include "dataset/zarr.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <string>

#include "testing/egoverse_test_writer.h"
#include "testing/testing.h"

namespace demian::dataset::zarr {
namespace {
namespace zarr_test {

using egoverse_fixture::ReadBytesFile;
using egoverse_fixture::WriteBytesFile;
using nlohmann::json;

std::string Bytes(std::initializer_list<int> v) {
  std::string s;
  for (int b : v) s.push_back(static_cast<char>(b));
  return s;
}

TEST(Crc32c, KnownVector) {
  // The CRC-32C check value of the standard test string.
  EXPECT_EQ(Crc32c("123456789"), 0xE3069283u);
  EXPECT_EQ(Crc32c(""), 0u);
}

// A uint8 array of shape [4], one shard of [4], inner chunks of [2], inner codecs bytes + zstd,
// index codecs bytes + crc32c at the end. Inner chunk 0 holds {1, 2}; inner chunk 1 was never
// written (reads as fill_value 7). Every byte below is computed by hand (the CRC with an
// independent bitwise implementation), not by the reader or the test writer.
const char* kTinyMeta = R"({
  "zarr_format": 3, "node_type": "array", "shape": [4], "data_type": "uint8",
  "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [4]}},
  "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
  "fill_value": 7,
  "codecs": [{"name": "sharding_indexed", "configuration": {
      "chunk_shape": [2],
      "codecs": [{"name": "bytes", "configuration": {"endian": "little"}},
                 {"name": "zstd", "configuration": {"level": 0, "checksum": false}}],
      "index_codecs": [{"name": "bytes", "configuration": {"endian": "little"}}, {"name": "crc32c"}],
      "index_location": "end"}}],
  "attributes": {"note": "tiny"}
})";

std::string TinyShard() {
  // zstd frame: magic 28 B5 2F FD; descriptor 0x20 (single segment, 1-byte content size);
  // content size 2; one raw last block of 2 bytes: header (2 << 3) | 1 = 0x11, 00, 00; data.
  std::string chunk0 = Bytes({0x28, 0xB5, 0x2F, 0xFD, 0x20, 0x02, 0x11, 0x00, 0x00, 0x01, 0x02});
  std::string index = Bytes({0, 0, 0, 0, 0, 0, 0, 0, 11, 0, 0, 0, 0, 0, 0, 0});    // chunk 0 at 0, 11 bytes
  index += std::string(16, '\xFF');                                                  // chunk 1: never written
  std::string crc = Bytes({0x76, 0x68, 0xD1, 0x2C});                                 // CRC-32C of the 32 bytes
  return chunk0 + index + crc;
}

TEST(Zarr, HandComputedTinyArray) {
  demian::testing::TempDir tmp;
  const std::string dir = tmp.path().string() + "/tiny";
  WriteBytesFile(dir + "/zarr.json", kTinyMeta);
  WriteBytesFile(dir + "/c/0", TinyShard());
  auto a = Array::Open(dir);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ((*a)->meta().shape, std::vector<int64_t>{4});
  EXPECT_EQ((*a)->meta().data_type, DataType::kUInt8);
  ASSERT_NE((*a)->meta().sharding(), nullptr);
  EXPECT_EQ((*a)->meta().read_chunk_shape(), std::vector<int64_t>{2});
  EXPECT_EQ((*a)->meta().attributes["note"], "tiny");
  EXPECT_EQ(*EncodedShardIndexSize((*a)->meta()), 36u);
  auto v = (*a)->ReadDoubles(4);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(*v, (std::vector<double>{1, 2, 7, 7}));
  auto two = (*a)->ReadDoubles(2);
  ASSERT_TRUE(two.ok());
  EXPECT_EQ(*two, (std::vector<double>{1, 2}));
  EXPECT_EQ((*a)->ReadDoubles(5).status().code(), StatusCode::kInvalidArgument);
}

TEST(Zarr, TestWriterMatchesHandComputedLayout) {
  // The writer the EgoVerse tests use lays shards out exactly like the hand-computed bytes
  // (chunks back to back, 16-byte entries, CRC-32C last).
  std::string chunk0 = Bytes({0x28, 0xB5, 0x2F, 0xFD, 0x20, 0x02, 0x11, 0x00, 0x00, 0x01, 0x02});
  EXPECT_EQ(egoverse_fixture::ShardBytes({chunk0, std::nullopt}), TinyShard());
}

TEST(Zarr, MissingShardReadsFill) {
  demian::testing::TempDir tmp;
  const std::string dir = tmp.path().string() + "/tiny";
  WriteBytesFile(dir + "/zarr.json", kTinyMeta);
  auto a = Array::Open(dir);
  ASSERT_TRUE(a.ok());
  auto v = (*a)->ReadDoubles(4);
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(*v, (std::vector<double>{7, 7, 7, 7}));
}

TEST(Zarr, CorruptShardIndexIsAChecksumError) {
  demian::testing::TempDir tmp;
  const std::string dir = tmp.path().string() + "/tiny";
  WriteBytesFile(dir + "/zarr.json", kTinyMeta);
  std::string shard = TinyShard();
  shard[shard.size() - 10] ^= 0x01;  // inside the index entries
  WriteBytesFile(dir + "/c/0", shard);
  auto a = Array::Open(dir);
  ASSERT_TRUE(a.ok());
  auto v = (*a)->ReadDoubles(4);
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), StatusCode::kCorrupt);
  EXPECT_NE(v.status().message().find("crc32c mismatch"), std::string::npos) << v.status().message();
  EXPECT_NE(v.status().message().find(dir + "/c/0"), std::string::npos) << v.status().message();
}

TEST(Zarr, IndexEntryOutsideTheShard) {
  ArrayMeta meta = *ParseArrayMetadata(kTinyMeta, "tiny/zarr.json");
  std::string index = Bytes({5, 0, 0, 0, 0, 0, 0, 0, 11, 0, 0, 0, 0, 0, 0, 0}) + std::string(16, '\xFF');
  egoverse_fixture::PutLe32(&index, Crc32c(index));
  auto r = DecodeShardIndex(meta, index, 47, "tiny/c/0");  // 11 data bytes + 36 index bytes
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("lies outside the shard's data bytes"), std::string::npos) << r.status().message();
  auto ok = DecodeShardIndex(meta, index, 52, "tiny/c/0");  // 16 data bytes: 5 + 11 fits
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ((*ok)[0]->offset, 5u);
  EXPECT_FALSE((*ok)[1].has_value());
  EXPECT_FALSE(DecodeShardIndex(meta, index.substr(1), 52, "x").ok());  // wrong index size
}

TEST(Zarr, TruncatedShardFile) {
  demian::testing::TempDir tmp;
  const std::string dir = tmp.path().string() + "/tiny";
  WriteBytesFile(dir + "/zarr.json", kTinyMeta);
  WriteBytesFile(dir + "/c/0", TinyShard().substr(0, 20));  // shorter than data + index
  auto v = (*Array::Open(dir))->ReadDoubles(4);
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), StatusCode::kCorrupt);
}

TEST(Zarr, UnsupportedMetadataIsNamed) {
  json base = json::parse(kTinyMeta);
  struct Case {
    std::function<void(json&)> edit;
    std::string expect;
  } cases[] = {
      {[](json& j) { j["zarr_format"] = 2; }, "zarr_format is 2"},
      {[](json& j) { j["data_type"] = json::array({{"text", "variable_length_bytes"}}); }, "structured types"},
      {[](json& j) { j["data_type"] = "complex128"; }, "'complex128' is not supported"},
      {[](json& j) { j["codecs"][0]["configuration"]["codecs"][1]["name"] = "blosc"; }, "codec 'blosc' is not supported"},
      {[](json& j) { j["codecs"][0]["configuration"]["chunk_shape"] = {3}; }, "not a multiple of the inner chunk shape"},
      {[](json& j) { j["codecs"][0]["configuration"]["chunk_shape"] = {2, 1}; }, "sharding chunk_shape has 2 dimensions"},
      {[](json& j) { j["chunk_grid"]["configuration"]["chunk_shape"] = {4, 4}; }, "chunk shape has 2 dimensions"},
      {[](json& j) { j["shape"] = {-1}; }, "'shape' value -1 is out of range"},
      {[](json& j) { j["codecs"][0]["configuration"]["codecs"][0]["name"] = "vlen-bytes"; }, "needs bytes, not 'vlen-bytes'"},
      {[](json& j) { j["codecs"][0]["configuration"]["index_codecs"][1]["name"] = "zstd"; }, "must have a fixed size"},
      {[](json& j) { j["node_type"] = "group"; }, "is a group, not an array"},
  };
  for (const auto& c : cases) {
    json j = base;
    c.edit(j);
    auto r = ParseArrayMetadata(j.dump(), "x/zarr.json");
    ASSERT_FALSE(r.ok()) << c.expect;
    EXPECT_EQ(r.status().code(), StatusCode::kCorrupt);
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << r.status().message();
    EXPECT_EQ(r.status().message().rfind("x/zarr.json", 0), 0u) << r.status().message();
  }
  EXPECT_FALSE(ParseArrayMetadata("{not json", "x").ok());
}

TEST(Zarr, VlenBytesLayoutAndErrors) {
  std::string ok;
  egoverse_fixture::PutLe32(&ok, 2);
  egoverse_fixture::PutLe32(&ok, 2);
  ok += "ab";
  egoverse_fixture::PutLe32(&ok, 1);
  ok += "c";
  auto items = DecodeVlenBytes(ok, 2, "x");
  ASSERT_TRUE(items.ok()) << items.status().ToString();
  EXPECT_EQ(*items, (std::vector<std::string>{"ab", "c"}));
  EXPECT_NE(DecodeVlenBytes(ok, 3, "x").status().message().find("2 items, the chunk shape holds 3"), std::string::npos);
  EXPECT_FALSE(DecodeVlenBytes(ok.substr(0, ok.size() - 1), 2, "x").ok());  // item cut short
  EXPECT_FALSE(DecodeVlenBytes(ok + "z", 2, "x").ok());                     // trailing byte
  std::string huge;
  egoverse_fixture::PutLe32(&huge, 0xFFFFFFFFu);
  EXPECT_FALSE(DecodeVlenBytes(huge, 0xFFFFFFFFll, "x").ok());  // no allocation from the count
}

TEST(Zarr, ZstdBounds) {
  std::vector<Codec> codecs(2);
  codecs[0].name = "bytes";
  codecs[1].name = "zstd";
  std::string frame = egoverse_fixture::ZstdCompress(std::string(1000, 'a'));
  auto full = DecodeBytesCodecs(codecs, frame, 1000, "x");
  ASSERT_TRUE(full.ok()) << full.status().ToString();
  EXPECT_EQ(full->size(), 1000u);
  auto small = DecodeBytesCodecs(codecs, frame, 999, "x");
  ASSERT_FALSE(small.ok());
  EXPECT_NE(small.status().message().find("999"), std::string::npos) << small.status().message();
  auto cut = DecodeBytesCodecs(codecs, frame.substr(0, frame.size() - 3), 1000, "x");
  EXPECT_FALSE(cut.ok());
  EXPECT_FALSE(DecodeBytesCodecs(codecs, "garbage!", 1000, "x").ok());
}

TEST(Zarr, UnshardedChunksAndV2Keys) {
  demian::testing::TempDir tmp;
  const std::string dir = tmp.path().string() + "/plain";
  json meta = {{"zarr_format", 3}, {"node_type", "array"}, {"shape", {3, 2}}, {"data_type", "int32"},
               {"chunk_grid", {{"name", "regular"}, {"configuration", {{"chunk_shape", {2, 2}}}}}},
               {"chunk_key_encoding", {{"name", "v2"}, {"configuration", {{"separator", "."}}}}},
               {"fill_value", -1},
               {"codecs", {{{"name", "bytes"}, {"configuration", {{"endian", "big"}}}}, {{"name", "crc32c"}}}}};
  WriteBytesFile(dir + "/zarr.json", meta.dump());
  // Chunk (0, 0): rows 0-1 = {10, 11, 12, 13}, big-endian int32, then the CRC-32C.
  std::string c0 = Bytes({0, 0, 0, 10, 0, 0, 0, 11, 0, 0, 0, 12, 0, 0, 0, 13});
  egoverse_fixture::PutLe32(&c0, Crc32c(c0));
  WriteBytesFile(dir + "/0.0", c0);  // chunk (1, 0) missing: row 2 is fill
  auto a = Array::Open(dir);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  auto v = (*a)->ReadDoubles(3);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(*v, (std::vector<double>{10, 11, 12, 13, -1, -1}));
  // A chunk of the wrong size is named.
  std::string short_chunk = Bytes({0, 0, 0, 1});
  egoverse_fixture::PutLe32(&short_chunk, Crc32c(short_chunk));
  WriteBytesFile(dir + "/1.0", short_chunk);
  auto bad = (*a)->ReadDoubles(3);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("decodes to 4 bytes"), std::string::npos) << bad.status().message();
}

TEST(Zarr, NodeMetadata) {
  demian::testing::TempDir tmp;
  EXPECT_EQ(ReadNodeMetadata(tmp.path().string()).status().code(), StatusCode::kNotFound);
  WriteBytesFile(tmp.path().string() + "/zarr.json", R"({"zarr_format":3,"node_type":"group","attributes":{"fps":30}})");
  auto m = ReadNodeMetadata(tmp.path().string());
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->node_type, "group");
  EXPECT_EQ(m->attributes["fps"], 30);
}

}  // namespace zarr_test
}  // namespace
}  // namespace demian::dataset::zarr
