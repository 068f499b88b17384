// egoverse_test_writer.h — test-only: writes Zarr v3 arrays and EgoVerse episodes the way the
// authors' writer does (zarr-python 3 `create_array(..., chunks, shards=full shape)` as called by
// egomimic/rldb/zarr/zarr_writer.py), so tests can check every field the reader returns.
//
// Layout written (what zarr-python 3 writes for those calls):
//   * group zarr.json {"zarr_format":3,"node_type":"group","attributes":{...}}
//   * one shard per array at c/0[/0...], codecs [sharding_indexed {chunk_shape, codecs [bytes
//     little | vlen-bytes, zstd], index_codecs [bytes little, crc32c], index_location end}]
//   * inner chunks equal to the fill value are not written (write_empty_chunks=False): their
//     index entries are 2^64-1 twice
//   * numeric arrays zero-padded, image arrays padded with copies of the last JPEG, to a multiple
//     of 100 frames; annotations as one JSON string per element, one chunk of all N.
// Header-only; the test binary links libzstd and libturbojpeg through demian_dataset.
// Ownership: the functions write files under the directory they are given and keep nothing.
// Thread-safety: free functions; concurrent calls must write to distinct directories.
#pragma once

#include <turbojpeg.h>
#include <zstd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "dataset/zarr.h"

namespace demian::dataset::egoverse_fixture {

using nlohmann::json;

inline void WriteBytesFile(const std::string& path, const std::string& bytes) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::runtime_error("cannot write " + path);
}

inline std::string ReadBytesFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline void PutLe32(std::string* s, uint32_t v) {
  for (int i = 0; i < 4; ++i) s->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
inline void PutLe64(std::string* s, uint64_t v) {
  for (int i = 0; i < 8; ++i) s->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

inline std::string ZstdCompress(const std::string& raw) {
  std::string out(ZSTD_compressBound(raw.size()), '\0');
  size_t n = ZSTD_compress(out.data(), out.size(), raw.data(), raw.size(), 3);
  if (ZSTD_isError(n)) throw std::runtime_error("zstd compress failed");
  out.resize(n);
  return out;
}

inline json Codec(const std::string& name, json config = nullptr) {
  json c{{"name", name}};
  if (!config.is_null()) c["configuration"] = std::move(config);
  return c;
}

// zarr.json of an array sharded as one shard of the whole shape.
inline json ShardedArrayMeta(const std::vector<int64_t>& shape, const std::vector<int64_t>& inner, const std::string& dtype,
                             json fill_value) {
  const bool vlen = dtype == "variable_length_bytes";
  json serializer = vlen ? Codec("vlen-bytes", json::object()) : Codec("bytes", {{"endian", "little"}});
  return {{"shape", shape},
          {"data_type", dtype},
          {"chunk_grid", {{"name", "regular"}, {"configuration", {{"chunk_shape", shape}}}}},
          {"chunk_key_encoding", {{"name", "default"}, {"configuration", {{"separator", "/"}}}}},
          {"fill_value", fill_value},
          {"codecs",
           {Codec("sharding_indexed",
                  {{"chunk_shape", inner},
                   {"codecs", {serializer, Codec("zstd", {{"level", 0}, {"checksum", false}})}},
                   {"index_codecs", {Codec("bytes", {{"endian", "little"}}), Codec("crc32c")}},
                   {"index_location", "end"}})}},
          {"attributes", json::object()},
          {"zarr_format", 3},
          {"node_type", "array"},
          {"storage_transformers", json::array()}};
}

// The shard file: encoded inner chunks (nullopt = not written) back to back, then the index.
inline std::string ShardBytes(const std::vector<std::optional<std::string>>& chunks) {
  std::string data, index;
  for (const auto& c : chunks) {
    if (!c) {
      PutLe64(&index, ~uint64_t{0});
      PutLe64(&index, ~uint64_t{0});
      continue;
    }
    PutLe64(&index, data.size());
    PutLe64(&index, c->size());
    data += *c;
  }
  PutLe32(&index, zarr::Crc32c(index));
  return data + index;
}

inline std::string ShardKey(size_t rank) {
  std::string k = "c";
  for (size_t i = 0; i < rank; ++i) k += "/0";
  return k;
}

inline void WriteGroup(const std::string& dir, const json& attrs) {
  WriteBytesFile(dir + "/zarr.json",
                 json{{"zarr_format", 3}, {"node_type", "group"}, {"attributes", attrs}, {"consolidated_metadata", nullptr}}.dump(2));
}

// A float64 (or int64) array of `shape` (row-major `values`), inner chunks of `inner_rows` rows
// holding every column, one shard. Chunks that are all zero are not written.
inline void WriteNumericArray(const std::string& dir, const std::vector<int64_t>& shape, int64_t inner_rows,
                              const std::vector<double>& values, const std::string& dtype = "float64") {
  std::vector<int64_t> inner = shape;
  inner[0] = inner_rows;
  int64_t width = 1;
  for (size_t d = 1; d < shape.size(); ++d) width *= shape[d];
  WriteBytesFile(dir + "/zarr.json", ShardedArrayMeta(shape, inner, dtype, dtype == "float64" ? json(0.0) : json(0)).dump(2));
  std::vector<std::optional<std::string>> chunks;
  for (int64_t r0 = 0; r0 < shape[0]; r0 += inner_rows) {
    std::string raw;
    bool empty = true;
    for (int64_t r = r0; r < r0 + inner_rows; ++r) {
      for (int64_t c = 0; c < width; ++c) {
        double v = r < shape[0] ? values[static_cast<size_t>(r * width + c)] : 0.0;
        empty = empty && v == 0.0;
        if (dtype == "float64") {
          uint64_t bits;
          std::memcpy(&bits, &v, 8);
          PutLe64(&raw, bits);
        } else {
          PutLe64(&raw, static_cast<uint64_t>(static_cast<int64_t>(v)));
        }
      }
    }
    chunks.push_back(empty ? std::nullopt : std::optional<std::string>(ZstdCompress(raw)));
  }
  WriteBytesFile(dir + "/" + ShardKey(shape.size()), ShardBytes(chunks));
}

// A one-dimensional variable_length_bytes array, `inner` elements per inner chunk, one shard.
inline void WriteBytesArray(const std::string& dir, const std::vector<std::string>& items, int64_t inner = 1) {
  const int64_t n = static_cast<int64_t>(items.size());
  WriteBytesFile(dir + "/zarr.json", ShardedArrayMeta({n}, {inner}, "variable_length_bytes", "").dump(2));
  std::vector<std::optional<std::string>> chunks;
  for (int64_t i0 = 0; i0 < n; i0 += inner) {
    std::string raw;
    PutLe32(&raw, static_cast<uint32_t>(inner));
    for (int64_t i = i0; i < i0 + inner; ++i) {
      const std::string& item = i < n ? items[static_cast<size_t>(i)] : std::string();
      PutLe32(&raw, static_cast<uint32_t>(item.size()));
      raw += item;
    }
    chunks.push_back(ZstdCompress(raw));
  }
  WriteBytesFile(dir + "/c/0", ShardBytes(chunks));
}

// A solid-colour RGB JPEG (libjpeg-turbo, as simplejpeg uses, quality 85 like ZarrWriter).
inline std::string SolidJpeg(int width, int height, uint8_t r, uint8_t g, uint8_t b) {
  std::vector<uint8_t> rgb(static_cast<size_t>(width) * height * 3);
  for (size_t i = 0; i < rgb.size(); i += 3) {
    rgb[i] = r;
    rgb[i + 1] = g;
    rgb[i + 2] = b;
  }
  tjhandle tj = tjInitCompress();
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  int rc = tjCompress2(tj, rgb.data(), width, width * 3, height, TJPF_RGB, &buf, &size, TJSAMP_420, 85, 0);
  std::string out = rc == 0 ? std::string(reinterpret_cast<char*>(buf), size) : std::string();
  tjFree(buf);
  tjDestroy(tj);
  if (out.empty()) throw std::runtime_error("jpeg encode failed");
  return out;
}

using Pose = std::array<double, 7>;  // x, y, z, qw, qx, qy, qz
constexpr double kSentinel = 1e9;

struct EpisodeSpec {
  std::string name;  // directory name, e.g. "2026-03-15-14-22-10-000000.zarr"
  int64_t frames = 0;
  int fps = 30;
  std::string embodiment = "human_bimanual";
  std::string task_name;
  std::string task_description;
  std::vector<Pose> left, right, head;  // empty = array not written
  std::vector<std::string> annotations;  // JSON texts; empty = array not written
  int width = 32, height = 24;
  bool write_images = true;
};

// Frame i of the test camera: red = 2 i mod 256, green 128 (the reader's frame i is checked by
// colour).
inline uint8_t FrameRed(int64_t i) { return static_cast<uint8_t>((2 * i) % 256); }

inline int64_t Padded(int64_t frames) { return (frames + 99) / 100 * 100; }

inline void WritePose(const std::string& dir, const std::vector<Pose>& poses, int64_t padded) {
  std::vector<double> v(static_cast<size_t>(padded) * 7, 0.0);
  for (size_t i = 0; i < poses.size() && i < static_cast<size_t>(padded); ++i) {
    std::copy(poses[i].begin(), poses[i].end(), v.begin() + i * 7);
  }
  WriteNumericArray(dir, {padded, 7}, 100, v);
}

inline void WriteEpisode(const std::string& root, const EpisodeSpec& s) {
  const std::string dir = root + "/" + s.name;
  const int64_t padded = Padded(s.frames);
  json features = json::object();
  if (s.write_images) {
    std::vector<std::string> jpegs;
    for (int64_t i = 0; i < padded; ++i) jpegs.push_back(SolidJpeg(s.width, s.height, FrameRed(std::min(i, s.frames - 1)), 128, 40));
    WriteBytesArray(dir + "/images.front_1", jpegs, 1);
    features["images.front_1"] = {{"dtype", "jpeg"}, {"shape", {s.height, s.width, 3}}, {"names", {"height", "width", "channel"}}};
  }
  struct P {
    const char* key;
    const std::vector<Pose>* poses;
  } poses[] = {{"left.obs_ee_pose", &s.left}, {"right.obs_ee_pose", &s.right}, {"obs_head_pose", &s.head}};
  for (const auto& p : poses) {
    if (p.poses->empty()) continue;
    WritePose(dir + "/" + p.key, *p.poses, padded);
    features[p.key] = {{"dtype", "float64"}, {"shape", {7}}, {"names", {"dim_0"}}};
  }
  if (!s.annotations.empty()) {
    WriteBytesArray(dir + "/annotations", s.annotations, static_cast<int64_t>(s.annotations.size()));
    features["annotations"] = {{"dtype", "json"}, {"shape", {s.annotations.size()}}, {"names", {"json"}}, {"format", "annotation_v1"}};
  }
  json K = {{200.0, 0.0, s.width / 2.0, 0.0}, {0.0, 200.0, s.height / 2.0, 0.0}, {0.0, 0.0, 1.0, 0.0}};
  WriteGroup(dir, {{"embodiment", s.embodiment},
                   {"total_frames", s.frames},
                   {"fps", s.fps},
                   {"task_name", s.task_name},
                   {"task_description", s.task_description},
                   {"intrinsics", {{"front_1", K}}},
                   {"extrinsics", nullptr},
                   {"features", features}});
}

inline std::string Span(const std::string& text, int64_t start, int64_t end_inclusive) {
  return json{{"text", text}, {"start_idx", start}, {"end_idx", end_inclusive}}.dump();
}

}  // namespace demian::dataset::egoverse_fixture
