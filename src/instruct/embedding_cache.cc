#include "instruct/embedding_cache.h"

#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>

namespace demian::instruct {

namespace {

constexpr char kMagic[8] = {'D', 'M', 'N', 'E', 'M', 'B', '0', '1'};
constexpr size_t kMaxIdBytes = 4096;

// The on-disk layout is little-endian; this machine family is too (x86-64, aarch64), which the
// static_assert below pins rather than byte-swapping every float.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "embedding cache assumes a little-endian host");

template <typename T>
void Put(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

class Reader {
 public:
  explicit Reader(const std::string& bytes) : p_(bytes.data()), end_(bytes.data() + bytes.size()) {}
  template <typename T>
  bool Get(T* v) {
    if (static_cast<size_t>(end_ - p_) < sizeof(T)) return false;
    std::memcpy(v, p_, sizeof(T));
    p_ += sizeof(T);
    return true;
  }
  bool Bytes(size_t n, const char** at) {
    if (static_cast<size_t>(end_ - p_) < n) return false;
    *at = p_;
    p_ += n;
    return true;
  }
  size_t left() const { return static_cast<size_t>(end_ - p_); }

 private:
  const char* p_;
  const char* end_;
};

}  // namespace

Result<EmbeddingMap> LoadEmbeddingCache(const std::string& path, int dim) {
  EmbeddingMap out;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return out;
  auto size = std::filesystem::file_size(path, ec);
  if (ec) return Status::Io(path + ": " + ec.message());
  if (size > (size_t{4} << 30)) return Status::Corrupt(path + ": larger than 4 GiB, not an embedding cache");
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Io(path + ": cannot open");
  std::string bytes(static_cast<size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (in.gcount() != static_cast<std::streamsize>(bytes.size())) return Status::Io(path + ": short read");

  Reader r(bytes);
  const char* magic = nullptr;
  if (!r.Bytes(sizeof kMagic, &magic) || std::memcmp(magic, kMagic, sizeof kMagic) != 0)
    return Status::Corrupt(path + ": not an embedding cache (bad magic)");
  uint32_t file_dim = 0, version = 0;
  uint64_t count = 0;
  if (!r.Get(&file_dim) || !r.Get(&version) || !r.Get(&count)) return Status::Corrupt(path + ": truncated header");
  if (file_dim != static_cast<uint32_t>(dim) || version != kEmbeddingVersion)
    return Status::Corrupt(path + ": written for embedding dim " + std::to_string(file_dim) + " version " +
                           std::to_string(version) + " (this build: " + std::to_string(dim) + " version " +
                           std::to_string(kEmbeddingVersion) + ")");
  const size_t entry_min = sizeof(uint16_t) + static_cast<size_t>(dim) * sizeof(float);
  if (count > r.left() / entry_min) return Status::Corrupt(path + ": entry count larger than the file");
  for (uint64_t i = 0; i < count; ++i) {
    uint16_t len = 0;
    const char* id = nullptr;
    const char* floats = nullptr;
    if (!r.Get(&len) || len > kMaxIdBytes || !r.Bytes(len, &id) ||
        !r.Bytes(static_cast<size_t>(dim) * sizeof(float), &floats))
      return Status::Corrupt(path + ": entry " + std::to_string(i) + " is truncated or malformed");
    std::vector<float> v(static_cast<size_t>(dim));
    std::memcpy(v.data(), floats, v.size() * sizeof(float));
    out[std::string(id, len)] = std::move(v);
  }
  if (r.left() != 0) return Status::Corrupt(path + ": trailing bytes after the last entry");
  return out;
}

Status SaveEmbeddingCache(const std::string& path, int dim, const EmbeddingMap& embeddings) {
  std::string out(kMagic, sizeof kMagic);
  Put<uint32_t>(out, static_cast<uint32_t>(dim));
  Put<uint32_t>(out, kEmbeddingVersion);
  uint64_t count = 0;
  for (const auto& [id, v] : embeddings)
    if (v.size() == static_cast<size_t>(dim) && id.size() <= kMaxIdBytes) ++count;
  Put<uint64_t>(out, count);
  for (const auto& [id, v] : embeddings) {
    if (v.size() != static_cast<size_t>(dim) || id.size() > kMaxIdBytes) continue;
    Put<uint16_t>(out, static_cast<uint16_t>(id.size()));
    out += id;
    out.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) return Status::Io(tmp + ": cannot create");
    f.write(out.data(), static_cast<std::streamsize>(out.size()));
    f.flush();
    if (!f) {
      std::remove(tmp.c_str());
      return Status::Io(tmp + ": write failed");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    return Status::Io(path + ": " + ec.message());
  }
  return Status::Ok();
}

}  // namespace demian::instruct
