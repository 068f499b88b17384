// embedding_cache.h — the embedded instructor's frame embeddings, kept beside the store.
//
// Building the retrieval index decodes the initial frames of every annotated episode, which on a
// large corpus takes minutes; `demian serve` and `demian instruct` would pay it at every start.
// The cache maps segment ids to their embeddings (instructor.h: EmbedFrames) in one binary file,
// by default `<store>.embeddings`:
//
//   "DMNEMB01"            8-byte magic
//   u32 dim, u32 version  embedding width (kEmbeddingDim) and kEmbeddingVersion
//   u64 count
//   count x { u16 id_len, id bytes, dim x f32 }   little-endian
//
// A file with another dim/version, a wrong magic, a short read or an implausible size is ignored
// as a whole (the index is rebuilt and the file rewritten), never trusted in part. Saves write a
// temporary file and rename it over the old one, so a kill leaves either version intact.
//
// Thread-safety: free functions; concurrent Saves to one path are last-writer-wins.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::instruct {

// Bumped whenever EmbedFrames changes what it computes.
inline constexpr uint32_t kEmbeddingVersion = 1;

using EmbeddingMap = std::map<std::string, std::vector<float>>;

// The cached embeddings, or an empty map when the file is absent. kCorrupt (with the reason)
// when it exists but cannot be used; callers then rebuild.
Result<EmbeddingMap> LoadEmbeddingCache(const std::string& path, int dim);

// Writes `embeddings` (entries whose size is not `dim` are skipped). Errors: kIo.
Status SaveEmbeddingCache(const std::string& path, int dim, const EmbeddingMap& embeddings);

}  // namespace demian::instruct
