// zarr.h — a minimal Zarr v3 reader: what the EgoVerse writer (zarr-python 3 `create_array`)
// produces, and nothing it does not.
//
// Supported (Zarr v3 core spec + the sharding extension):
//   * node metadata `zarr.json` (zarr_format 3, node_type "group" | "array", attributes);
//   * arrays with a `regular` chunk grid, chunk_key_encoding `default` ("c/0/1", separator "/"
//     or ".") or `v2` ("0.1"), fill_value (numbers, "NaN", "Infinity", "-Infinity", "0x..." bit
//     patterns, base64 strings for bytes);
//   * data types bool, int8..int64, uint8..uint64, float32, float64 and variable_length_bytes;
//   * codecs: `bytes` (little or big endian), `vlen-bytes` (numcodecs VLenBytes layout: uint32
//     item count, then per item a uint32 length and the bytes, all little-endian), `zstd`,
//     `crc32c`, and `sharding_indexed` (inner chunk_shape, inner codecs, index_codecs,
//     index_location "end" | "start"). A shard index is 16 bytes per inner chunk (uint64
//     offset, uint64 nbytes; both 2^64-1 for a chunk that was never written) encoded by its
//     index codecs (zarr-python: bytes + crc32c, so 16 n + 4 bytes).
// Missing chunk files and missing inner chunks read as fill_value. Anything else (transpose,
// gzip, blosc, structured dtypes, storage transformers, irregular grids) is refused with
// kCorrupt naming the file and the field, not guessed at.
//
// Bounds on untrusted files: zarr.json at most 16 MiB; at most 8 dimensions; an array at most
// 2^40 elements by shape; an inner chunk at most 256 MiB encoded or decoded; a shard index at
// most 16 Mi inner chunks; vlen items are checked against the bytes that hold them.
//
// Ownership: Array is a value holding its metadata and a lazily filled cache of shard indexes.
// Thread-safety: every const method may be called from several threads; the cache has a mutex.
// Errors: kNotFound — zarr.json missing; kCorrupt — metadata or bytes that do not parse, a
// checksum mismatch, a chunk of the wrong size (the message names the file); kInvalidArgument —
// an element index outside the array.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/status.h"

namespace demian::dataset::zarr {

enum class DataType {
  kBool, kInt8, kInt16, kInt32, kInt64, kUInt8, kUInt16, kUInt32, kUInt64, kFloat32, kFloat64,
  kVariableLengthBytes,
};
// The Zarr v3 name ("float64", "variable_length_bytes", ...).
const char* DataTypeName(DataType t);
// Bytes per element; 0 for variable_length_bytes.
int ItemSize(DataType t);

// One codec of a `codecs` list. name: "bytes", "vlen-bytes", "zstd", "crc32c",
// "sharding_indexed". big_endian: `bytes` only. For sharding_indexed: the inner chunk shape,
// inner codecs, index codecs and where the index is.
struct Codec {
  std::string name;
  bool big_endian = false;
  std::vector<int64_t> inner_chunk_shape;
  std::vector<Codec> inner_codecs;
  std::vector<Codec> index_codecs;
  bool index_at_end = true;
};

struct ArrayMeta {
  std::vector<int64_t> shape;
  DataType data_type = DataType::kFloat64;
  std::vector<int64_t> chunk_shape;  // the chunk grid (the shard shape when sharded)
  std::vector<Codec> codecs;
  nlohmann::json fill_value;
  nlohmann::json attributes = nlohmann::json::object();
  bool v2_key_encoding = false;  // "0.1" instead of "c/0/1"
  char separator = '/';

  // The sharding codec when the array is sharded (codecs is exactly [sharding_indexed]).
  const Codec* sharding() const;
  // The unit one decode yields: the inner chunk shape when sharded, else chunk_shape.
  const std::vector<int64_t>& read_chunk_shape() const;
};

// Parses an array's zarr.json text. `where` names the file in errors.
Result<ArrayMeta> ParseArrayMetadata(std::string_view json_text, const std::string& where);

// Node metadata: `node_type` ("group" or "array") and `attributes` of a zarr.json.
struct NodeMeta {
  std::string node_type;
  nlohmann::json attributes = nlohmann::json::object();
};
Result<NodeMeta> ParseNodeMetadata(std::string_view json_text, const std::string& where);
// Reads <dir>/zarr.json. kNotFound when it does not exist.
Result<NodeMeta> ReadNodeMetadata(const std::string& dir);

// Where each inner chunk of a shard is: offsets and sizes into the shard's bytes; nullopt for
// a chunk that was never written (reads as fill_value).
struct ChunkLocation {
  uint64_t offset = 0;
  uint64_t nbytes = 0;
};
using ShardIndex = std::vector<std::optional<ChunkLocation>>;

// Number of inner chunks per shard (product of shard / inner along each axis).
int64_t InnerChunksPerShard(const ArrayMeta& meta);
// Decodes and validates the index of a shard of `shard_size` bytes from its encoded index bytes
// (the last — or first — 16 n + index-codec overhead bytes). Every location must lie inside
// the shard's data part.
Result<ShardIndex> DecodeShardIndex(const ArrayMeta& meta, std::string_view encoded_index, uint64_t shard_size,
                                    const std::string& where);
// Size in bytes of the encoded shard index.
Result<uint64_t> EncodedShardIndexSize(const ArrayMeta& meta);

// Runs the bytes->bytes codecs of `codecs` (everything after the array->bytes codec) backwards
// over `encoded`: zstd decompression (output at most `max_out` bytes), crc32c verification.
Result<std::string> DecodeBytesCodecs(const std::vector<Codec>& codecs, std::string_view encoded, size_t max_out,
                                      const std::string& where);
// The numcodecs VLenBytes layout: exactly `count` items.
Result<std::vector<std::string>> DecodeVlenBytes(std::string_view data, int64_t count, const std::string& where);

// CRC-32C (Castagnoli), as the crc32c codec stores it (little-endian after the data).
uint32_t Crc32c(std::string_view data);

// One array of a store on disk.
class Array {
 public:
  // Reads <dir>/zarr.json (node_type must be "array").
  static Result<std::shared_ptr<const Array>> Open(const std::string& dir);

  const ArrayMeta& meta() const { return meta_; }
  const std::string& dir() const { return dir_; }

  // The first `rows` rows (along axis 0) of a numeric array, every element as a double, C
  // order. kInvalidArgument: rows > shape[0] or a variable_length_bytes array.
  Result<std::vector<double>> ReadDoubles(int64_t rows) const;

  // Element `i` of a one-dimensional variable_length_bytes array; nullopt when its chunk was
  // never written and the fill value is empty.
  Result<std::optional<std::string>> ReadBytes(int64_t i) const;
  // Elements [0, count) of a one-dimensional variable_length_bytes array (fill value for
  // missing chunks).
  Result<std::vector<std::string>> ReadAllBytes(int64_t count) const;

 private:
  Array(std::string dir, ArrayMeta meta) : dir_(std::move(dir)), meta_(std::move(meta)) {}

  // The decoded bytes of read-chunk `coords` (after the bytes->bytes codecs, before the
  // array->bytes codec), or nullopt when it was never written.
  Result<std::optional<std::string>> ReadChunk(const std::vector<int64_t>& coords) const;
  std::string ChunkKey(const std::vector<int64_t>& grid_coords) const;
  Result<std::shared_ptr<const ShardIndex>> LoadShardIndex(const std::string& path, uint64_t size) const;
  // Bytes decoded by the array->bytes codec of a read chunk.
  const Codec& SerializerCodec() const;
  const std::vector<Codec>& ChunkCodecs() const;

  std::string dir_;
  ArrayMeta meta_;
  mutable std::mutex mu_;
  mutable std::map<std::string, std::shared_ptr<const ShardIndex>> shard_indexes_;  // by shard path
};

}  // namespace demian::dataset::zarr
