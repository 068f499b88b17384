// zarr.cc — Zarr v3 metadata, codecs and the sharding index (see zarr.h for what is supported).
//
// Self-contained on purpose (status, nlohmann_json and libzstd only) so fuzz/zarr_fuzz can build
// it without the rest of the dataset module.

#include "dataset/zarr.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <zstd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>

#include "common/base64.h"

namespace demian::dataset::zarr {
namespace {

using nlohmann::json;

constexpr uint64_t kMaxMetadataBytes = 16u << 20;
constexpr uint64_t kMaxChunkBytes = 256u << 20;
constexpr int64_t kMaxElements = int64_t{1} << 40;
constexpr int64_t kMaxInnerChunks = int64_t{16} << 20;
constexpr int64_t kMaxDoubles = int64_t{1} << 27;  // ReadDoubles output: 1 GiB of doubles
constexpr size_t kMaxRank = 8;
constexpr uint64_t kMissing = std::numeric_limits<uint64_t>::max();

Status Bad(const std::string& where, const std::string& what) { return Status::Corrupt(where + ": " + what); }

// A JSON value for an error message: never throws (invalid UTF-8 is replaced), at most 80 chars.
std::string Dump(const json& j) {
  std::string s = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return s.size() > 80 ? s.substr(0, 77) + "..." : s;
}

// obj[key] as a string: `fallback` when absent; an error when present but not a string.
Status StringField(const json& obj, const char* key, const std::string& where, const std::string& what,
                   std::string fallback, std::string* out) {
  *out = std::move(fallback);
  auto it = obj.find(key);
  if (it == obj.end()) return Status::Ok();
  if (!it->is_string()) return Bad(where, what + " is " + Dump(*it) + ", not a string");
  *out = it->get<std::string>();
  return Status::Ok();
}

uint32_t Le32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return uint32_t{u[0]} | uint32_t{u[1]} << 8 | uint32_t{u[2]} << 16 | uint32_t{u[3]} << 24;
}

uint64_t Le64(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = v << 8 | u[i];
  return v;
}

uint64_t Be64(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = v << 8 | u[i];
  return v;
}

struct TypeInfo {
  const char* name;
  DataType type;
  int size;
};
constexpr TypeInfo kTypes[] = {
    {"bool", DataType::kBool, 1},       {"int8", DataType::kInt8, 1},       {"int16", DataType::kInt16, 2},
    {"int32", DataType::kInt32, 4},     {"int64", DataType::kInt64, 8},     {"uint8", DataType::kUInt8, 1},
    {"uint16", DataType::kUInt16, 2},   {"uint32", DataType::kUInt32, 4},   {"uint64", DataType::kUInt64, 8},
    {"float32", DataType::kFloat32, 4}, {"float64", DataType::kFloat64, 8},
    {"variable_length_bytes", DataType::kVariableLengthBytes, 0},
};

// A list of integers, each in [lo, hi], at most kMaxRank long.
Status IntList(const json& j, const std::string& where, const std::string& key, int64_t lo, int64_t hi,
               std::vector<int64_t>* out) {
  if (!j.is_array()) return Bad(where, "'" + key + "' is not a list of integers");
  if (j.size() > kMaxRank) return Bad(where, "'" + key + "' has " + std::to_string(j.size()) + " dimensions (at most 8)");
  out->clear();
  for (const auto& e : j) {
    if (!e.is_number_integer() && !e.is_number_unsigned()) return Bad(where, "'" + key + "' is not a list of integers");
    if (e.is_number_unsigned() && e.get<uint64_t>() > static_cast<uint64_t>(hi)) {
      return Bad(where, "'" + key + "' value " + Dump(e) + " is out of range");
    }
    int64_t v = e.get<int64_t>();
    if (v < lo || v > hi) return Bad(where, "'" + key + "' value " + std::to_string(v) + " is out of range");
    out->push_back(v);
  }
  return Status::Ok();
}

// Product of the extents, or -1 past kMaxElements.
int64_t Product(const std::vector<int64_t>& v) {
  int64_t p = 1;
  for (int64_t x : v) {
    if (x == 0) return 0;
    if (p > kMaxElements / x) return -1;
    p *= x;
  }
  return p;
}

bool IsSerializer(const std::string& n) { return n == "bytes" || n == "vlen-bytes" || n == "sharding_indexed"; }

Status ParseCodecList(const json& j, const std::string& where, const std::string& key, int depth,
                      std::vector<Codec>* out);

Status ParseCodec(const json& j, const std::string& where, const std::string& key, int depth, Codec* out) {
  json config = json::object();
  if (j.is_string()) {
    out->name = j.get<std::string>();
  } else if (j.is_object() && j.contains("name") && j["name"].is_string()) {
    out->name = j["name"].get<std::string>();
    if (auto it = j.find("configuration"); it != j.end()) {
      if (!it->is_object()) return Bad(where, "'" + key + "' codec '" + out->name + "' has a non-object configuration");
      config = *it;
    }
  } else {
    return Bad(where, "'" + key + "' holds a codec without a name");
  }
  const std::string& n = out->name;
  if (n == "bytes") {
    if (auto it = config.find("endian"); it != config.end() && !it->is_null()) {
      if (!it->is_string() || (*it != "little" && *it != "big")) return Bad(where, "'" + key + "' bytes endian must be little or big");
      out->big_endian = *it == "big";
    }
  } else if (n == "vlen-bytes" || n == "zstd" || n == "crc32c") {
    // zstd's level and checksum only matter to the writer: the frame says what it holds.
  } else if (n == "sharding_indexed") {
    if (depth > 0) return Bad(where, "nested sharding_indexed codecs are not supported");
    auto cs = config.find("chunk_shape");
    if (cs == config.end()) return Bad(where, "'" + key + "' sharding_indexed has no chunk_shape");
    DEMIAN_RETURN_IF_ERROR(IntList(*cs, where, key + ".chunk_shape", 0, kMaxElements, &out->inner_chunk_shape));
    auto cc = config.find("codecs");
    if (cc == config.end()) return Bad(where, "'" + key + "' sharding_indexed has no codecs");
    DEMIAN_RETURN_IF_ERROR(ParseCodecList(*cc, where, key + ".codecs", depth + 1, &out->inner_codecs));
    if (auto ic = config.find("index_codecs"); ic != config.end()) {
      DEMIAN_RETURN_IF_ERROR(ParseCodecList(*ic, where, key + ".index_codecs", depth + 1, &out->index_codecs));
    } else {  // spec default
      out->index_codecs.resize(2);
      out->index_codecs[0].name = "bytes";
      out->index_codecs[1].name = "crc32c";
    }
    if (out->index_codecs.empty() || out->index_codecs[0].name != "bytes") {
      return Bad(where, "'" + key + "' shard index codecs must start with 'bytes'");
    }
    for (size_t i = 1; i < out->index_codecs.size(); ++i) {
      if (out->index_codecs[i].name != "crc32c") {
        return Bad(where, "'" + key + "' shard index codec '" + out->index_codecs[i].name +
                              "' is not supported (only bytes and crc32c: the index must have a fixed size)");
      }
    }
    if (auto il = config.find("index_location"); il != config.end()) {
      if (!il->is_string() || (*il != "end" && *il != "start")) return Bad(where, "'" + key + "' index_location must be end or start");
      out->index_at_end = *il == "end";
    }
  } else {
    return Bad(where, "codec '" + n + "' is not supported (supported: bytes, vlen-bytes, zstd, crc32c, sharding_indexed)");
  }
  return Status::Ok();
}

// One serializer (array->bytes) first, then bytes->bytes codecs.
Status ParseCodecList(const json& j, const std::string& where, const std::string& key, int depth,
                      std::vector<Codec>* out) {
  if (!j.is_array() || j.empty()) return Bad(where, "'" + key + "' is not a non-empty list of codecs");
  if (j.size() > 16) return Bad(where, "'" + key + "' has more than 16 codecs");
  out->clear();
  for (size_t i = 0; i < j.size(); ++i) {
    Codec c;
    DEMIAN_RETURN_IF_ERROR(ParseCodec(j[i], where, key, depth, &c));
    bool serializer = IsSerializer(c.name);
    if (i == 0 && !serializer) {
      return Bad(where, "'" + key + "' starts with '" + c.name + "', not an array-to-bytes codec (bytes, vlen-bytes, sharding_indexed)");
    }
    if (i > 0 && serializer) return Bad(where, "'" + key + "' has a second array-to-bytes codec '" + c.name + "'");
    out->push_back(std::move(c));
  }
  return Status::Ok();
}

int64_t Crc32cOverhead(const std::vector<Codec>& codecs) {
  int64_t n = 0;
  for (size_t i = 1; i < codecs.size(); ++i) n += codecs[i].name == "crc32c" ? 4 : 0;
  return n;
}

std::array<uint32_t, 256> MakeCrcTable() {
  std::array<uint32_t, 256> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = c & 1 ? 0x82F63B78u ^ (c >> 1) : c >> 1;
    t[i] = c;
  }
  return t;
}

Result<std::string> Zstd(std::string_view in, size_t max_out, const std::string& where) {
  if (in.empty()) return Bad(where, "zstd: empty input");
  std::unique_ptr<ZSTD_DCtx, size_t (*)(ZSTD_DCtx*)> ctx(ZSTD_createDCtx(), ZSTD_freeDCtx);
  if (!ctx) return Status::Internal(where + ": zstd: cannot allocate a decompression context");
  // Frames name their size in the usual case; use it (bounded) to allocate once.
  unsigned long long declared = ZSTD_getFrameContentSize(in.data(), in.size());
  if (declared == ZSTD_CONTENTSIZE_ERROR) return Bad(where, "zstd: not a zstd frame");
  if (declared != ZSTD_CONTENTSIZE_UNKNOWN && declared > max_out) {
    return Bad(where, "zstd: frame declares " + std::to_string(declared) + " bytes, more than the " +
                          std::to_string(max_out) + " this chunk can hold");
  }
  std::string out;
  out.resize(declared != ZSTD_CONTENTSIZE_UNKNOWN ? std::max<size_t>(static_cast<size_t>(declared), 1)
                                                   : std::min<size_t>(max_out + 1, 1 << 16));
  ZSTD_inBuffer ib{in.data(), in.size(), 0};
  size_t produced = 0;
  size_t ret = 1;
  while (true) {
    if (produced == out.size()) {
      if (out.size() > max_out) return Bad(where, "zstd: decompresses to more than " + std::to_string(max_out) + " bytes");
      out.resize(std::min<size_t>(out.size() * 2, max_out + 1));
    }
    ZSTD_outBuffer ob{out.data(), out.size(), produced};
    ret = ZSTD_decompressStream(ctx.get(), &ob, &ib);
    if (ZSTD_isError(ret)) return Bad(where, std::string("zstd: ") + ZSTD_getErrorName(ret));
    produced = ob.pos;
    if (produced > max_out) return Bad(where, "zstd: decompresses to more than " + std::to_string(max_out) + " bytes");
    if (ib.pos == ib.size && ret == 0) break;           // every frame complete
    if (ib.pos == ib.size && ob.pos < ob.size) break;  // input exhausted mid-frame
  }
  if (ret != 0) return Bad(where, "zstd: truncated frame");
  out.resize(produced);
  return out;
}

Result<double> FillDouble(const ArrayMeta& m, const std::string& where) {
  const json& f = m.fill_value;
  if (f.is_null()) return 0.0;
  if (f.is_boolean()) return f.get<bool>() ? 1.0 : 0.0;
  if (f.is_number()) return f.get<double>();
  if (f.is_string()) {
    std::string s = f.get<std::string>();
    if (s == "NaN") return std::numeric_limits<double>::quiet_NaN();
    if (s == "Infinity") return std::numeric_limits<double>::infinity();
    if (s == "-Infinity") return -std::numeric_limits<double>::infinity();
    if (s.size() > 2 && s.size() <= 18 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
      uint64_t bits = 0;
      for (size_t i = 2; i < s.size(); ++i) {
        char c = s[i];
        int v = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
        if (v < 0) return Bad(where, "fill_value '" + s + "' is not a hex bit pattern");
        bits = bits << 4 | static_cast<uint64_t>(v);
      }
      if (m.data_type == DataType::kFloat32) {
        uint32_t b = static_cast<uint32_t>(bits);
        float x;
        std::memcpy(&x, &b, 4);
        return static_cast<double>(x);
      }
      double x;
      std::memcpy(&x, &bits, 8);
      return x;
    }
  }
  return Bad(where, "fill_value " + Dump(f) + " is not a number for data_type " + DataTypeName(m.data_type));
}

Result<std::string> FillBytes(const ArrayMeta& m, const std::string& where) {
  const json& f = m.fill_value;
  if (f.is_null()) return std::string();
  if (f.is_string()) return Base64Decode(f.get<std::string>(), Base64Padding::kLenient, where + ": fill_value");
  if (f.is_array()) {
    std::string out;
    for (const auto& e : f) {
      if (!e.is_number_unsigned() || e.get<uint64_t>() > 255) return Bad(where, "fill_value is not a list of bytes");
      out.push_back(static_cast<char>(e.get<uint64_t>()));
    }
    return out;
  }
  return Bad(where, "fill_value " + Dump(f) + " is not bytes");
}

double Element(DataType t, const char* p, bool big_endian) {
  char buf[8];
  int n = ItemSize(t);
  std::memcpy(buf, p, static_cast<size_t>(n));
  if (big_endian) std::reverse(buf, buf + n);
  switch (t) {
    case DataType::kBool: return buf[0] != 0 ? 1.0 : 0.0;
    case DataType::kInt8: { int8_t v; std::memcpy(&v, buf, 1); return v; }
    case DataType::kInt16: { int16_t v; std::memcpy(&v, buf, 2); return v; }
    case DataType::kInt32: { int32_t v; std::memcpy(&v, buf, 4); return v; }
    case DataType::kInt64: { int64_t v; std::memcpy(&v, buf, 8); return static_cast<double>(v); }
    case DataType::kUInt8: { uint8_t v; std::memcpy(&v, buf, 1); return v; }
    case DataType::kUInt16: { uint16_t v; std::memcpy(&v, buf, 2); return v; }
    case DataType::kUInt32: { uint32_t v; std::memcpy(&v, buf, 4); return v; }
    case DataType::kUInt64: { uint64_t v; std::memcpy(&v, buf, 8); return static_cast<double>(v); }
    case DataType::kFloat32: { float v; std::memcpy(&v, buf, 4); return v; }
    case DataType::kFloat64: { double v; std::memcpy(&v, buf, 8); return v; }
    case DataType::kVariableLengthBytes: break;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

// --- files ----------------------------------------------------------------------------------

class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }

 private:
  int fd_;
};

// Size of a regular file; nullopt when it does not exist.
Result<std::optional<uint64_t>> FileSize(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT || errno == ENOTDIR) return std::optional<uint64_t>();
    return Status::Io(path + ": " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) return Bad(path, "is not a regular file");
  return std::optional<uint64_t>(static_cast<uint64_t>(st.st_size));
}

Result<std::string> ReadRange(const std::string& path, uint64_t offset, uint64_t n) {
  Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (fd.get() < 0) return Status::Io(path + ": cannot open: " + std::strerror(errno));
  std::string out(static_cast<size_t>(n), '\0');
  uint64_t done = 0;
  while (done < n) {
    ssize_t r = ::pread(fd.get(), out.data() + done, static_cast<size_t>(n - done), static_cast<off_t>(offset + done));
    if (r < 0) {
      if (errno == EINTR) continue;
      return Status::Io(path + ": read failed: " + std::strerror(errno));
    }
    if (r == 0) return Bad(path, "ends at byte " + std::to_string(offset + done) + ", before the " +
                                     std::to_string(n) + " bytes wanted at offset " + std::to_string(offset));
    done += static_cast<uint64_t>(r);
  }
  return out;
}

Result<std::string> ReadMetadataFile(const std::string& dir) {
  std::string path = dir + "/zarr.json";
  DEMIAN_ASSIGN_OR_RETURN(std::optional<uint64_t> size, FileSize(path));
  if (!size) return Status::NotFound(path + ": missing (not a Zarr v3 node)");
  if (*size > kMaxMetadataBytes) return Bad(path, "larger than 16 MiB: not Zarr metadata");
  return ReadRange(path, 0, *size);
}

}  // namespace

const char* DataTypeName(DataType t) {
  for (const auto& ti : kTypes) {
    if (ti.type == t) return ti.name;
  }
  return "unknown";
}

int ItemSize(DataType t) {
  for (const auto& ti : kTypes) {
    if (ti.type == t) return ti.size;
  }
  return 0;
}

uint32_t Crc32c(std::string_view data) {
  static const std::array<uint32_t, 256> table = MakeCrcTable();
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char b : data) c = table[(c ^ b) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

const Codec* ArrayMeta::sharding() const {
  return codecs.size() == 1 && codecs[0].name == "sharding_indexed" ? &codecs[0] : nullptr;
}

const std::vector<int64_t>& ArrayMeta::read_chunk_shape() const {
  const Codec* s = sharding();
  return s ? s->inner_chunk_shape : chunk_shape;
}

Result<NodeMeta> ParseNodeMetadata(std::string_view text, const std::string& where) {
  json j = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) return Bad(where, "not a JSON object");
  auto fmt = j.find("zarr_format");
  if (fmt == j.end()) return Bad(where, "no zarr_format (Zarr v2 stores are not supported)");
  if (!fmt->is_number_integer() || fmt->get<int64_t>() != 3) return Bad(where, "zarr_format is " + Dump(*fmt) + ", not 3");
  NodeMeta m;
  auto nt = j.find("node_type");
  if (nt == j.end() || !nt->is_string()) return Bad(where, "no node_type");
  m.node_type = nt->get<std::string>();
  if (m.node_type != "group" && m.node_type != "array") return Bad(where, "node_type '" + m.node_type + "' is neither group nor array");
  if (auto a = j.find("attributes"); a != j.end() && !a->is_null()) {
    if (!a->is_object()) return Bad(where, "attributes is not an object");
    m.attributes = *a;
  }
  return m;
}

Result<ArrayMeta> ParseArrayMetadata(std::string_view text, const std::string& where) {
  DEMIAN_ASSIGN_OR_RETURN(NodeMeta node, ParseNodeMetadata(text, where));
  if (node.node_type != "array") return Bad(where, "is a " + node.node_type + ", not an array");
  json j = json::parse(text.begin(), text.end(), nullptr, false);
  ArrayMeta m;
  m.attributes = std::move(node.attributes);

  auto shape = j.find("shape");
  if (shape == j.end()) return Bad(where, "no shape");
  DEMIAN_RETURN_IF_ERROR(IntList(*shape, where, "shape", 0, kMaxElements, &m.shape));
  if (Product(m.shape) < 0) return Bad(where, "shape has more than 2^40 elements");

  auto dt = j.find("data_type");
  if (dt == j.end()) return Bad(where, "no data_type");
  if (!dt->is_string()) return Bad(where, "data_type " + Dump(*dt) + " is not supported (structured types are not)");
  bool known = false;
  for (const auto& ti : kTypes) {
    if (*dt == ti.name) {
      m.data_type = ti.type;
      known = true;
    }
  }
  if (!known) return Bad(where, "data_type '" + dt->get<std::string>() + "' is not supported");

  auto grid = j.find("chunk_grid");
  if (grid == j.end() || !grid->is_object()) return Bad(where, "no chunk_grid");
  std::string grid_name;
  DEMIAN_RETURN_IF_ERROR(StringField(*grid, "name", where, "chunk_grid.name", "", &grid_name));
  if (grid_name != "regular") return Bad(where, "chunk_grid is not 'regular'");
  auto gc = grid->find("configuration");
  if (gc == grid->end() || !gc->is_object() || !gc->contains("chunk_shape")) return Bad(where, "chunk_grid has no chunk_shape");
  // A zero extent is only meaningful for an empty axis (an empty annotations array): such an
  // array has no chunks, and nothing below divides by it.
  DEMIAN_RETURN_IF_ERROR(IntList((*gc)["chunk_shape"], where, "chunk_grid.chunk_shape", 0, kMaxElements, &m.chunk_shape));
  if (m.chunk_shape.size() != m.shape.size()) {
    return Bad(where, "chunk shape has " + std::to_string(m.chunk_shape.size()) + " dimensions, the array " +
                          std::to_string(m.shape.size()));
  }
  for (size_t d = 0; d < m.shape.size(); ++d) {
    if (m.chunk_shape[d] == 0 && m.shape[d] != 0) return Bad(where, "chunk shape is 0 along non-empty axis " + std::to_string(d));
  }
  if (Product(m.chunk_shape) < 0) return Bad(where, "chunk shape has more than 2^40 elements");

  if (auto enc = j.find("chunk_key_encoding"); enc != j.end()) {
    if (!enc->is_object()) return Bad(where, "chunk_key_encoding is not an object");
    std::string name;
    DEMIAN_RETURN_IF_ERROR(StringField(*enc, "name", where, "chunk_key_encoding.name", "default", &name));
    if (name != "default" && name != "v2") return Bad(where, "chunk_key_encoding '" + name + "' is not supported");
    m.v2_key_encoding = name == "v2";
    m.separator = m.v2_key_encoding ? '.' : '/';
    if (auto c = enc->find("configuration"); c != enc->end() && c->is_object()) {
      if (auto s = c->find("separator"); s != c->end()) {
        if (!s->is_string() || (*s != "/" && *s != ".")) return Bad(where, "chunk key separator must be '/' or '.'");
        m.separator = s->get<std::string>()[0];
      }
    }
  }
  if (auto st = j.find("storage_transformers"); st != j.end() && !(st->is_array() && st->empty())) {
    return Bad(where, "storage_transformers are not supported");
  }
  m.fill_value = j.contains("fill_value") ? j["fill_value"] : json();

  auto codecs = j.find("codecs");
  if (codecs == j.end()) return Bad(where, "no codecs");
  DEMIAN_RETURN_IF_ERROR(ParseCodecList(*codecs, where, "codecs", 0, &m.codecs));
  const bool vlen = m.data_type == DataType::kVariableLengthBytes;
  auto check_serializer = [&](const std::vector<Codec>& list, const std::string& key) -> Status {
    const std::string& s = list[0].name;
    if (vlen && s != "vlen-bytes") return Bad(where, key + ": variable_length_bytes needs vlen-bytes, not '" + s + "'");
    if (!vlen && s != "bytes") return Bad(where, key + ": data_type " + std::string(DataTypeName(m.data_type)) + " needs bytes, not '" + s + "'");
    return Status::Ok();
  };
  if (m.codecs[0].name == "sharding_indexed") {
    if (m.codecs.size() != 1) return Bad(where, "codecs after sharding_indexed are not supported");
    const Codec& s = m.codecs[0];
    if (s.inner_chunk_shape.size() != m.shape.size()) {
      return Bad(where, "sharding chunk_shape has " + std::to_string(s.inner_chunk_shape.size()) + " dimensions, the array " +
                            std::to_string(m.shape.size()));
    }
    int64_t n = 1;
    for (size_t d = 0; d < m.shape.size(); ++d) {
      if (s.inner_chunk_shape[d] == 0 || m.chunk_shape[d] == 0) {
        if (m.shape[d] != 0) return Bad(where, "sharding chunk shape is 0 along non-empty axis " + std::to_string(d));
        n = 0;
        continue;
      }
      if (m.chunk_shape[d] % s.inner_chunk_shape[d] != 0) {
        return Bad(where, "shard shape " + std::to_string(m.chunk_shape[d]) + " is not a multiple of the inner chunk shape " +
                              std::to_string(s.inner_chunk_shape[d]) + " along axis " + std::to_string(d));
      }
      n *= m.chunk_shape[d] / s.inner_chunk_shape[d];
      if (n > kMaxInnerChunks) return Bad(where, "a shard holds more than 16 Mi inner chunks");
    }
    DEMIAN_RETURN_IF_ERROR(check_serializer(s.inner_codecs, "sharding codecs"));
  } else {
    DEMIAN_RETURN_IF_ERROR(check_serializer(m.codecs, "codecs"));
  }
  return m;
}

Result<NodeMeta> ReadNodeMetadata(const std::string& dir) {
  DEMIAN_ASSIGN_OR_RETURN(std::string text, ReadMetadataFile(dir));
  return ParseNodeMetadata(text, dir + "/zarr.json");
}

int64_t InnerChunksPerShard(const ArrayMeta& meta) {
  const Codec* s = meta.sharding();
  if (!s) return 1;
  int64_t n = 1;
  for (size_t d = 0; d < meta.chunk_shape.size(); ++d) {
    n *= s->inner_chunk_shape[d] == 0 ? 0 : meta.chunk_shape[d] / s->inner_chunk_shape[d];
  }
  return n;
}

Result<uint64_t> EncodedShardIndexSize(const ArrayMeta& meta) {
  const Codec* s = meta.sharding();
  if (!s) return Status::InvalidArgument("array is not sharded");
  return static_cast<uint64_t>(InnerChunksPerShard(meta)) * 16 + static_cast<uint64_t>(Crc32cOverhead(s->index_codecs));
}

Result<std::string> DecodeBytesCodecs(const std::vector<Codec>& codecs, std::string_view encoded, size_t max_out,
                                      const std::string& where) {
  std::string data(encoded);
  for (size_t i = codecs.size(); i-- > 1;) {
    const std::string& n = codecs[i].name;
    if (n == "zstd") {
      // The output still carries the checksums of crc32c codecs listed before this one.
      size_t limit = max_out;
      for (size_t k = 1; k < i; ++k) limit += codecs[k].name == "crc32c" ? 4 : 0;
      DEMIAN_ASSIGN_OR_RETURN(data, Zstd(data, limit, where));
    } else if (n == "crc32c") {
      if (data.size() < 4) return Bad(where, "crc32c: " + std::to_string(data.size()) + " bytes, too short for a checksum");
      uint32_t stored = Le32(data.data() + data.size() - 4);
      data.resize(data.size() - 4);
      uint32_t actual = Crc32c(data);
      if (stored != actual) {
        char buf[80];
        std::snprintf(buf, sizeof buf, "crc32c mismatch (stored %08x, computed %08x)", stored, actual);
        return Bad(where, buf);
      }
    } else {
      return Bad(where, "codec '" + n + "' is not a bytes-to-bytes codec");
    }
  }
  if (data.size() > max_out) return Bad(where, std::to_string(data.size()) + " bytes, more than the " + std::to_string(max_out) + " expected");
  return data;
}

Result<std::vector<std::string>> DecodeVlenBytes(std::string_view data, int64_t count, const std::string& where) {
  if (data.size() < 4) return Bad(where, "vlen-bytes: " + std::to_string(data.size()) + " bytes, no item count");
  uint32_t n = Le32(data.data());
  if (static_cast<int64_t>(n) != count) {
    return Bad(where, "vlen-bytes: " + std::to_string(n) + " items, the chunk shape holds " + std::to_string(count));
  }
  // Every item needs at least its 4-byte length: bounds the allocation by the input's size.
  if (static_cast<uint64_t>(n) > (data.size() - 4) / 4) return Bad(where, "vlen-bytes: item count " + std::to_string(n) + " exceeds the data");
  std::vector<std::string> out;
  out.reserve(n);
  size_t at = 4;
  for (uint32_t i = 0; i < n; ++i) {
    if (data.size() - at < 4) return Bad(where, "vlen-bytes: item " + std::to_string(i) + " has no length");
    uint32_t len = Le32(data.data() + at);
    at += 4;
    if (len > data.size() - at) {
      return Bad(where, "vlen-bytes: item " + std::to_string(i) + " claims " + std::to_string(len) + " bytes, " +
                            std::to_string(data.size() - at) + " remain");
    }
    out.emplace_back(data.substr(at, len));
    at += len;
  }
  if (at != data.size()) return Bad(where, "vlen-bytes: " + std::to_string(data.size() - at) + " trailing bytes");
  return out;
}

Result<ShardIndex> DecodeShardIndex(const ArrayMeta& meta, std::string_view encoded, uint64_t shard_size,
                                    const std::string& where) {
  const Codec* s = meta.sharding();
  if (!s) return Status::InvalidArgument(where + ": array is not sharded");
  DEMIAN_ASSIGN_OR_RETURN(uint64_t want, EncodedShardIndexSize(meta));
  if (encoded.size() != want) {
    return Bad(where, "shard index is " + std::to_string(encoded.size()) + " bytes, expected " + std::to_string(want));
  }
  if (shard_size < want) {
    return Bad(where, "shard is " + std::to_string(shard_size) + " bytes, smaller than its " + std::to_string(want) + "-byte index");
  }
  const int64_t n = InnerChunksPerShard(meta);
  DEMIAN_ASSIGN_OR_RETURN(std::string raw, DecodeBytesCodecs(s->index_codecs, encoded, static_cast<size_t>(n) * 16, where + " (shard index)"));
  if (raw.size() != static_cast<size_t>(n) * 16) return Bad(where, "shard index decodes to " + std::to_string(raw.size()) + " bytes");
  const bool big = s->index_codecs[0].big_endian;
  const uint64_t lo = s->index_at_end ? 0 : want;
  const uint64_t hi = s->index_at_end ? shard_size - want : shard_size;
  ShardIndex index(static_cast<size_t>(n));
  for (int64_t k = 0; k < n; ++k) {
    const char* p = raw.data() + k * 16;
    uint64_t offset = big ? Be64(p) : Le64(p);
    uint64_t nbytes = big ? Be64(p + 8) : Le64(p + 8);
    if (offset == kMissing && nbytes == kMissing) continue;
    if (offset < lo || offset > hi || nbytes > hi - offset) {
      return Bad(where, "shard index entry " + std::to_string(k) + " (offset " + std::to_string(offset) + ", " +
                            std::to_string(nbytes) + " bytes) lies outside the shard's data bytes [" + std::to_string(lo) +
                            ", " + std::to_string(hi) + ")");
    }
    if (nbytes > kMaxChunkBytes) return Bad(where, "inner chunk " + std::to_string(k) + " is larger than 256 MiB");
    index[static_cast<size_t>(k)] = ChunkLocation{offset, nbytes};
  }
  return index;
}

// --- Array ----------------------------------------------------------------------------------

Result<std::shared_ptr<const Array>> Array::Open(const std::string& dir) {
  DEMIAN_ASSIGN_OR_RETURN(std::string text, ReadMetadataFile(dir));
  DEMIAN_ASSIGN_OR_RETURN(ArrayMeta meta, ParseArrayMetadata(text, dir + "/zarr.json"));
  return std::shared_ptr<const Array>(new Array(dir, std::move(meta)));
}

const std::vector<Codec>& Array::ChunkCodecs() const {
  const Codec* s = meta_.sharding();
  return s ? s->inner_codecs : meta_.codecs;
}

const Codec& Array::SerializerCodec() const { return ChunkCodecs()[0]; }

std::string Array::ChunkKey(const std::vector<int64_t>& c) const {
  std::string key = meta_.v2_key_encoding ? "" : "c";
  for (size_t d = 0; d < c.size(); ++d) {
    if (!key.empty()) key += meta_.separator;
    key += std::to_string(c[d]);
  }
  if (key.empty()) key = "0";
  return key;
}

Result<std::shared_ptr<const ShardIndex>> Array::LoadShardIndex(const std::string& path, uint64_t size) const {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (auto it = shard_indexes_.find(path); it != shard_indexes_.end()) return it->second;
  }
  DEMIAN_ASSIGN_OR_RETURN(uint64_t n, EncodedShardIndexSize(meta_));
  if (size < n) return Bad(path, "shard is " + std::to_string(size) + " bytes, smaller than its " + std::to_string(n) + "-byte index");
  const bool at_end = meta_.sharding()->index_at_end;
  DEMIAN_ASSIGN_OR_RETURN(std::string encoded, ReadRange(path, at_end ? size - n : 0, n));
  DEMIAN_ASSIGN_OR_RETURN(ShardIndex index, DecodeShardIndex(meta_, encoded, size, path));
  auto shared = std::make_shared<const ShardIndex>(std::move(index));
  std::lock_guard<std::mutex> lock(mu_);
  shard_indexes_.emplace(path, shared);
  return shared;
}

Result<std::optional<std::string>> Array::ReadChunk(const std::vector<int64_t>& coords) const {
  const std::vector<int64_t>& rc = meta_.read_chunk_shape();
  uint64_t max_out = kMaxChunkBytes;
  if (SerializerCodec().name == "bytes") {
    int64_t elems = Product(rc);
    if (elems < 0 || static_cast<uint64_t>(elems) > kMaxChunkBytes / static_cast<uint64_t>(ItemSize(meta_.data_type))) {
      return Bad(dir_, "a chunk of shape larger than 256 MiB");
    }
    max_out = static_cast<uint64_t>(elems) * static_cast<uint64_t>(ItemSize(meta_.data_type));
  }
  const Codec* s = meta_.sharding();
  if (!s) {
    std::string path = dir_ + "/" + ChunkKey(coords);
    DEMIAN_ASSIGN_OR_RETURN(std::optional<uint64_t> size, FileSize(path));
    if (!size) return std::optional<std::string>();
    if (*size > kMaxChunkBytes) return Bad(path, "chunk larger than 256 MiB");
    DEMIAN_ASSIGN_OR_RETURN(std::string encoded, ReadRange(path, 0, *size));
    DEMIAN_ASSIGN_OR_RETURN(std::string data, DecodeBytesCodecs(meta_.codecs, encoded, static_cast<size_t>(max_out), path));
    return std::optional<std::string>(std::move(data));
  }
  std::vector<int64_t> shard(coords.size());
  int64_t linear = 0;
  for (size_t d = 0; d < coords.size(); ++d) {
    int64_t per = meta_.chunk_shape[d] / rc[d];
    shard[d] = coords[d] / per;
    linear = linear * per + coords[d] % per;
  }
  std::string path = dir_ + "/" + ChunkKey(shard);
  DEMIAN_ASSIGN_OR_RETURN(std::optional<uint64_t> size, FileSize(path));
  if (!size) return std::optional<std::string>();
  DEMIAN_ASSIGN_OR_RETURN(std::shared_ptr<const ShardIndex> index, LoadShardIndex(path, *size));
  const auto& loc = (*index)[static_cast<size_t>(linear)];
  if (!loc) return std::optional<std::string>();
  DEMIAN_ASSIGN_OR_RETURN(std::string encoded, ReadRange(path, loc->offset, loc->nbytes));
  std::string where = path + " (inner chunk " + std::to_string(linear) + ")";
  DEMIAN_ASSIGN_OR_RETURN(std::string data, DecodeBytesCodecs(s->inner_codecs, encoded, static_cast<size_t>(max_out), where));
  return std::optional<std::string>(std::move(data));
}

Result<std::vector<double>> Array::ReadDoubles(int64_t rows) const {
  const auto& m = meta_;
  if (m.data_type == DataType::kVariableLengthBytes) return Status::InvalidArgument(dir_ + ": not a numeric array");
  if (m.shape.empty()) return Status::InvalidArgument(dir_ + ": a zero-dimensional array has no rows");
  if (rows < 0 || rows > m.shape[0]) {
    return Status::InvalidArgument(dir_ + ": " + std::to_string(rows) + " rows asked, the array has " + std::to_string(m.shape[0]));
  }
  std::vector<int64_t> out_shape = m.shape;
  out_shape[0] = rows;
  int64_t total = Product(out_shape);
  if (total < 0 || total > kMaxDoubles) return Bad(dir_, "more than 2^27 values to read");
  DEMIAN_ASSIGN_OR_RETURN(double fill, FillDouble(m, dir_ + "/zarr.json"));
  std::vector<double> out(static_cast<size_t>(total), fill);
  if (total == 0) return out;
  const std::vector<int64_t>& rc = m.read_chunk_shape();
  const size_t rank = m.shape.size();
  const int64_t chunk_elems = Product(rc);
  const int item = ItemSize(m.data_type);
  const bool big = SerializerCodec().big_endian;
  std::vector<int64_t> grid(rank);
  for (size_t d = 0; d < rank; ++d) grid[d] = (out_shape[d] + rc[d] - 1) / rc[d];
  std::vector<int64_t> c(rank, 0), local(rank), global(rank);
  while (true) {
    DEMIAN_ASSIGN_OR_RETURN(std::optional<std::string> data, ReadChunk(c));
    if (data) {
      if (data->size() != static_cast<size_t>(chunk_elems) * static_cast<size_t>(item)) {
        return Bad(dir_, "chunk " + ChunkKey(c) + " decodes to " + std::to_string(data->size()) + " bytes, a chunk of shape " +
                             nlohmann::json(rc).dump() + " of " + DataTypeName(m.data_type) + " is " +
                             std::to_string(chunk_elems * item));
      }
      for (int64_t l = 0; l < chunk_elems; ++l) {
        int64_t rem = l;
        bool inside = true;
        for (size_t d = rank; d-- > 0;) {
          local[d] = rem % rc[d];
          rem /= rc[d];
          global[d] = c[d] * rc[d] + local[d];
          inside = inside && global[d] < out_shape[d];
        }
        if (!inside) continue;
        int64_t flat = 0;
        for (size_t d = 0; d < rank; ++d) flat = flat * out_shape[d] + global[d];
        out[static_cast<size_t>(flat)] = Element(m.data_type, data->data() + l * item, big);
      }
    }
    size_t d = rank;
    while (d-- > 0) {
      if (++c[d] < grid[d]) break;
      c[d] = 0;
    }
    if (d == static_cast<size_t>(-1)) break;
  }
  return out;
}

Result<std::optional<std::string>> Array::ReadBytes(int64_t i) const {
  const auto& m = meta_;
  if (m.data_type != DataType::kVariableLengthBytes || m.shape.size() != 1) {
    return Status::InvalidArgument(dir_ + ": not a one-dimensional variable_length_bytes array");
  }
  if (i < 0 || i >= m.shape[0]) {
    return Status::InvalidArgument(dir_ + ": element " + std::to_string(i) + " outside the array's " + std::to_string(m.shape[0]));
  }
  const int64_t per = m.read_chunk_shape()[0];
  DEMIAN_ASSIGN_OR_RETURN(std::optional<std::string> data, ReadChunk({i / per}));
  if (!data) {
    DEMIAN_ASSIGN_OR_RETURN(std::string fill, FillBytes(m, dir_ + "/zarr.json"));
    if (fill.empty()) return std::optional<std::string>();
    return std::optional<std::string>(std::move(fill));
  }
  DEMIAN_ASSIGN_OR_RETURN(std::vector<std::string> items, DecodeVlenBytes(*data, per, dir_ + " chunk " + ChunkKey({i / per})));
  return std::optional<std::string>(std::move(items[static_cast<size_t>(i % per)]));
}

Result<std::vector<std::string>> Array::ReadAllBytes(int64_t count) const {
  const auto& m = meta_;
  if (m.data_type != DataType::kVariableLengthBytes || m.shape.size() != 1) {
    return Status::InvalidArgument(dir_ + ": not a one-dimensional variable_length_bytes array");
  }
  if (count < 0 || count > m.shape[0]) {
    return Status::InvalidArgument(dir_ + ": " + std::to_string(count) + " elements asked, the array has " + std::to_string(m.shape[0]));
  }
  std::vector<std::string> out;
  const int64_t per = m.read_chunk_shape()[0];
  for (int64_t c = 0; c * per < count; ++c) {
    DEMIAN_ASSIGN_OR_RETURN(std::optional<std::string> data, ReadChunk({c}));
    std::vector<std::string> items;
    if (data) {
      DEMIAN_ASSIGN_OR_RETURN(items, DecodeVlenBytes(*data, per, dir_ + " chunk " + ChunkKey({c})));
    } else {
      DEMIAN_ASSIGN_OR_RETURN(std::string fill, FillBytes(m, dir_ + "/zarr.json"));
      items.assign(static_cast<size_t>(per), fill);
    }
    for (int64_t k = 0; k < per && c * per + k < count; ++k) out.push_back(std::move(items[static_cast<size_t>(k)]));
  }
  return out;
}

}  // namespace demian::dataset::zarr
