// zarr_fuzz — libFuzzer target for the Zarr v3 decoding an EgoVerse store goes through
// (dataset/zarr.h): array metadata, the sharding index, the bytes-to-bytes codecs (zstd, crc32c)
// and the vlen-bytes layout. Files come from other labs: no input may crash, hang or allocate
// without bound. The first byte picks what the rest is fed to. Invariants checked: every shard
// index location lies inside the shard's data bytes; decoded chunks never exceed the bound asked
// for; vlen items account for no more bytes than the input holds.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "dataset/zarr.h"

namespace zarr = demian::dataset::zarr;

namespace {

// The metadata the EgoVerse writer produces for a (200, 7) float64 pose array.
const char* kPoseMeta = R"({"zarr_format":3,"node_type":"array","shape":[200,7],"data_type":"float64",
 "chunk_grid":{"name":"regular","configuration":{"chunk_shape":[200,7]}},
 "chunk_key_encoding":{"name":"default","configuration":{"separator":"/"}},"fill_value":0.0,
 "codecs":[{"name":"sharding_indexed","configuration":{"chunk_shape":[100,7],
   "codecs":[{"name":"bytes","configuration":{"endian":"little"}},{"name":"zstd","configuration":{"level":0,"checksum":false}}],
   "index_codecs":[{"name":"bytes","configuration":{"endian":"little"}},{"name":"crc32c"}],"index_location":"end"}}]})";

const char* kImageMeta = R"({"zarr_format":3,"node_type":"array","shape":[4],"data_type":"variable_length_bytes",
 "chunk_grid":{"name":"regular","configuration":{"chunk_shape":[4]}},"fill_value":"",
 "codecs":[{"name":"sharding_indexed","configuration":{"chunk_shape":[1],
   "codecs":[{"name":"vlen-bytes"},{"name":"zstd","configuration":{"level":0}}],
   "index_codecs":[{"name":"bytes","configuration":{"endian":"little"}},{"name":"crc32c"}]}}]})";

void Shard(const zarr::ArrayMeta& meta, std::string_view shard, bool vlen) {
  auto index_size = zarr::EncodedShardIndexSize(meta);
  if (!index_size.ok() || shard.size() < *index_size) return;
  auto index = zarr::DecodeShardIndex(meta, shard.substr(shard.size() - *index_size), shard.size(), "fuzz");
  if (!index.ok()) return;
  const uint64_t data_bytes = shard.size() - *index_size;
  const auto& inner = meta.sharding()->inner_codecs;
  for (const auto& loc : *index) {
    if (!loc) continue;
    if (loc->offset > data_bytes || loc->nbytes > data_bytes - loc->offset) std::abort();
    std::string_view chunk = shard.substr(loc->offset, loc->nbytes);
    const size_t bound = vlen ? (1u << 20) : 100 * 7 * 8;
    auto data = zarr::DecodeBytesCodecs(inner, chunk, bound, "fuzz");
    if (!data.ok()) continue;
    if (data->size() > bound) std::abort();
    if (vlen) {
      auto items = zarr::DecodeVlenBytes(*data, 1, "fuzz");
      if (items.ok() && (*items)[0].size() > data->size()) std::abort();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const int mode = data[0] % 4;
  std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
  static const zarr::ArrayMeta pose = *zarr::ParseArrayMetadata(kPoseMeta, "pose");
  static const zarr::ArrayMeta image = *zarr::ParseArrayMetadata(kImageMeta, "image");
  switch (mode) {
    case 0: {
      auto meta = zarr::ParseArrayMetadata(rest, "fuzz/zarr.json");
      if (meta.ok()) {
        (void)meta->read_chunk_shape();
        if (meta->sharding()) (void)zarr::EncodedShardIndexSize(*meta);
      }
      (void)zarr::ParseNodeMetadata(rest, "fuzz/zarr.json");
      break;
    }
    case 1: Shard(pose, rest, false); break;
    case 2: Shard(image, rest, true); break;
    case 3: {
      const int64_t count = size > 1 ? data[1] % 8 : 1;
      auto items = zarr::DecodeVlenBytes(rest, count, "fuzz");
      if (items.ok()) {
        size_t total = 0;
        for (const auto& s : *items) total += s.size() + 4;
        if (total + 4 != rest.size()) std::abort();
      }
      (void)zarr::Crc32c(rest);
      break;
    }
  }
  return 0;
}
