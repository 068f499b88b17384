#include "serve/openpi_codec.h"

#include <cmath>
#include <cstring>
#include <limits>

namespace demian::serve {

namespace {

enum class Kind { kNil, kBool, kUint, kInt, kFloat32, kFloat64, kStr, kBin, kExt, kArray, kMap };

// The decoded header of one msgpack value starting at some offset.
struct Head {
  Kind kind = Kind::kNil;
  size_t header_size = 0;  // bytes of the header (type byte + length/value bytes)
  uint64_t length = 0;     // payload bytes (str/bin/ext) or element count (array/map)
  uint64_t u = 0;          // kUint
  int64_t i = 0;           // kInt
  double f = 0;            // kFloat32/kFloat64
  bool b = false;          // kBool
};

uint64_t ReadBigEndian(const unsigned char* p, int n) {
  uint64_t v = 0;
  for (int k = 0; k < n; ++k) v = (v << 8) | p[k];
  return v;
}

Status Truncated(size_t at) {
  return Status::Corrupt("msgpack frame is truncated at byte " + std::to_string(at));
}

// Reads the header of the value at `pos`. Checks that the header itself and, for str/bin/ext,
// the payload lie inside `bytes`; arrays and maps are checked as their elements are read.
Result<Head> ReadHead(std::string_view bytes, size_t pos) {
  if (pos >= bytes.size()) return Truncated(pos);
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data()) + pos;
  const size_t avail = bytes.size() - pos;
  const unsigned char t = p[0];
  Head h;
  auto need = [&](size_t n) { return avail >= n; };
  auto fixed = [&](int n) -> bool {  // header of 1 + n bytes
    h.header_size = 1 + n;
    return need(1 + n);
  };
  if (t <= 0x7f) {
    h.kind = Kind::kUint, h.u = t, h.header_size = 1;
  } else if (t <= 0x8f) {
    h.kind = Kind::kMap, h.length = t & 0x0f, h.header_size = 1;
  } else if (t <= 0x9f) {
    h.kind = Kind::kArray, h.length = t & 0x0f, h.header_size = 1;
  } else if (t <= 0xbf) {
    h.kind = Kind::kStr, h.length = t & 0x1f, h.header_size = 1;
  } else if (t >= 0xe0) {
    h.kind = Kind::kInt, h.i = static_cast<int8_t>(t), h.header_size = 1;
  } else {
    switch (t) {
      case 0xc0: h.kind = Kind::kNil, h.header_size = 1; break;
      case 0xc1: return Status::Corrupt("msgpack frame has the reserved byte 0xc1 at byte " + std::to_string(pos));
      case 0xc2: case 0xc3: h.kind = Kind::kBool, h.b = (t == 0xc3), h.header_size = 1; break;
      case 0xc4: case 0xc5: case 0xc6: {
        int n = 1 << (t - 0xc4);
        if (!fixed(n)) return Truncated(pos);
        h.kind = Kind::kBin, h.length = ReadBigEndian(p + 1, n);
        break;
      }
      case 0xc7: case 0xc8: case 0xc9: {
        int n = 1 << (t - 0xc7);
        if (!fixed(n + 1)) return Truncated(pos);  // length then the ext type byte
        h.kind = Kind::kExt, h.length = ReadBigEndian(p + 1, n);
        break;
      }
      case 0xca:
        if (!fixed(4)) return Truncated(pos);
        {
          uint32_t bits = static_cast<uint32_t>(ReadBigEndian(p + 1, 4));
          float f;
          std::memcpy(&f, &bits, 4);
          h.kind = Kind::kFloat32, h.f = f;
        }
        break;
      case 0xcb:
        if (!fixed(8)) return Truncated(pos);
        {
          uint64_t bits = ReadBigEndian(p + 1, 8);
          double d;
          std::memcpy(&d, &bits, 8);
          h.kind = Kind::kFloat64, h.f = d;
        }
        break;
      case 0xcc: case 0xcd: case 0xce: case 0xcf: {
        int n = 1 << (t - 0xcc);
        if (!fixed(n)) return Truncated(pos);
        h.kind = Kind::kUint, h.u = ReadBigEndian(p + 1, n);
        break;
      }
      case 0xd0: case 0xd1: case 0xd2: case 0xd3: {
        int n = 1 << (t - 0xd0);
        if (!fixed(n)) return Truncated(pos);
        uint64_t raw = ReadBigEndian(p + 1, n);
        // Sign-extend from n bytes.
        if (n < 8 && (raw >> (8 * n - 1)) & 1) raw |= ~uint64_t{0} << (8 * n);
        h.kind = Kind::kInt, h.i = static_cast<int64_t>(raw);
        break;
      }
      case 0xd4: case 0xd5: case 0xd6: case 0xd7: case 0xd8:
        h.kind = Kind::kExt, h.length = uint64_t{1} << (t - 0xd4);
        if (!fixed(1)) return Truncated(pos);
        break;
      case 0xd9: case 0xda: case 0xdb: {
        int n = 1 << (t - 0xd9);
        if (!fixed(n)) return Truncated(pos);
        h.kind = Kind::kStr, h.length = ReadBigEndian(p + 1, n);
        break;
      }
      case 0xdc: case 0xdd: {
        int n = 2 << (t - 0xdc);
        if (!fixed(n)) return Truncated(pos);
        h.kind = Kind::kArray, h.length = ReadBigEndian(p + 1, n);
        break;
      }
      case 0xde: case 0xdf: {
        int n = 2 << (t - 0xde);
        if (!fixed(n)) return Truncated(pos);
        h.kind = Kind::kMap, h.length = ReadBigEndian(p + 1, n);
        break;
      }
      default:
        return Status::Internal("msgpack type byte not handled");
    }
  }
  if (h.kind == Kind::kStr || h.kind == Kind::kBin || h.kind == Kind::kExt) {
    if (h.length > avail - h.header_size) return Truncated(pos);
  }
  return h;
}

// Skips one complete value at `pos`, returning the offset just after it.
class Skipper {
 public:
  Skipper(std::string_view bytes, const ScanLimits& limits) : bytes_(bytes), limits_(limits) {}

  Result<size_t> Skip(size_t pos, int depth) {
    DEMIAN_ASSIGN_OR_RETURN(Head h, ReadHead(bytes_, pos));
    size_t next = pos + h.header_size;
    switch (h.kind) {
      case Kind::kStr: case Kind::kBin: case Kind::kExt:
        return next + h.length;
      case Kind::kArray: case Kind::kMap: {
        if (depth >= limits_.max_depth) {
          return Status::Corrupt("msgpack frame nests deeper than " + std::to_string(limits_.max_depth) +
                                 " levels at byte " + std::to_string(pos));
        }
        uint64_t n = h.kind == Kind::kMap ? h.length * 2 : h.length;
        // Each element takes at least one byte: a count beyond the remaining bytes is a lie.
        if (n > bytes_.size() - next) return Truncated(pos);
        items_ += h.length;
        if (items_ > limits_.max_items) {
          return Status::Corrupt("msgpack frame has more than " + std::to_string(limits_.max_items) + " items");
        }
        for (uint64_t k = 0; k < n; ++k) {
          DEMIAN_ASSIGN_OR_RETURN(next, Skip(next, depth + 1));
        }
        return next;
      }
      default:
        return next;
    }
  }

 private:
  std::string_view bytes_;
  const ScanLimits& limits_;
  uint64_t items_ = 0;
};

std::optional<std::string_view> TextOf(std::string_view bytes, size_t pos) {
  auto h = ReadHead(bytes, pos);
  if (!h.ok() || (h->kind != Kind::kStr && h->kind != Kind::kBin)) return std::nullopt;
  return bytes.substr(pos + h->header_size, h->length);
}

// Entries of a nested map value (already validated by ScanMap, but decoders may also be
// called on arbitrary bytes by the fuzz target, so this re-validates).
Result<std::vector<MapEntry>> ScanValueMap(std::string_view value) { return ScanMap(value); }

Result<int64_t> DecodeInt(std::string_view value) {
  DEMIAN_ASSIGN_OR_RETURN(Head h, ReadHead(value, 0));
  if (h.header_size != value.size()) return Status::Corrupt("expected an integer");
  if (h.kind == Kind::kUint) {
    if (h.u > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) return Status::Corrupt("integer out of range");
    return static_cast<int64_t>(h.u);
  }
  if (h.kind == Kind::kInt) return h.i;
  return Status::Corrupt("expected an integer");
}

}  // namespace

Result<std::vector<MapEntry>> ScanMap(std::string_view frame, const ScanLimits& limits) {
  DEMIAN_ASSIGN_OR_RETURN(Head h, ReadHead(frame, 0));
  if (h.kind != Kind::kMap) return Status::Corrupt("expected a msgpack map at the top level of the frame");
  if (h.length > frame.size()) return Truncated(0);
  Skipper skipper(frame, limits);
  std::vector<MapEntry> entries;
  entries.reserve(h.length);
  size_t pos = h.header_size;
  for (uint64_t k = 0; k < h.length; ++k) {
    MapEntry e;
    DEMIAN_ASSIGN_OR_RETURN(size_t key_end, skipper.Skip(pos, 1));
    e.key = {pos, key_end - pos};
    e.key_text = TextOf(frame, pos);
    DEMIAN_ASSIGN_OR_RETURN(size_t value_end, skipper.Skip(key_end, 1));
    e.value = {key_end, value_end - key_end};
    pos = value_end;
    entries.push_back(e);
  }
  if (pos != frame.size()) {
    return Status::Corrupt("msgpack frame has " + std::to_string(frame.size() - pos) +
                           " trailing bytes after the map");
  }
  return entries;
}

int FindKey(std::string_view frame, const std::vector<MapEntry>& entries, std::string_view key) {
  for (size_t k = 0; k < entries.size(); ++k) {
    if (entries[k].key_text && *entries[k].key_text == key) return static_cast<int>(k);
  }
  return -1;
}

Result<std::string_view> DecodeStr(std::string_view value) {
  DEMIAN_ASSIGN_OR_RETURN(Head h, ReadHead(value, 0));
  if (h.kind != Kind::kStr || h.header_size + h.length != value.size()) return Status::Corrupt("expected a msgpack str");
  return value.substr(h.header_size, h.length);
}

int64_t NdArrayView::elements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

size_t DtypeItemSize(std::string_view dtype) {
  // numpy's dtype.str: byte order ('<', '>', '|', '='), kind, item size.
  if (dtype.size() < 3) return 0;
  char order = dtype[0];
  if (order != '<' && order != '>' && order != '|' && order != '=') return 0;
  char kind = dtype[1];
  std::string_view size = dtype.substr(2);
  if (kind == 'b' && size == "1") return 1;
  if (kind == 'u' || kind == 'i') {
    if (size == "1") return 1;
    if (size == "2") return 2;
    if (size == "4") return 4;
    if (size == "8") return 8;
  }
  if (kind == 'f') {
    if (size == "2") return 2;
    if (size == "4") return 4;
    if (size == "8") return 8;
  }
  return 0;
}

Result<NdArrayView> DecodeNdArray(std::string_view value) {
  auto entries = ScanValueMap(value);
  if (!entries.ok()) return Status::Corrupt("expected a numpy array map: " + entries.status().message());
  int marker = FindKey(value, *entries, "__ndarray__");
  if (marker < 0) return Status::Corrupt("expected a numpy array map (no __ndarray__ key)");
  int data = FindKey(value, *entries, "data");
  int dtype = FindKey(value, *entries, "dtype");
  int shape = FindKey(value, *entries, "shape");
  if (data < 0 || dtype < 0 || shape < 0) return Status::Corrupt("numpy array map lacks data, dtype or shape");
  NdArrayView out;
  // dtype is a str when written by numpy (dtype.str); accept bin as well.
  auto dtype_text = TextOf(value, (*entries)[dtype].value.offset);
  if (!dtype_text) return Status::Corrupt("numpy array dtype is not a string");
  out.dtype = std::string(*dtype_text);
  size_t item = DtypeItemSize(out.dtype);
  if (item == 0) return Status::Corrupt("numpy array dtype '" + out.dtype + "' is not supported");
  std::string_view data_bytes = (*entries)[data].value.In(value);
  DEMIAN_ASSIGN_OR_RETURN(Head dh, ReadHead(data_bytes, 0));
  if (dh.kind != Kind::kBin && dh.kind != Kind::kStr) return Status::Corrupt("numpy array data is not bytes");
  out.data = data_bytes.substr(dh.header_size, dh.length);
  std::string_view shape_bytes = (*entries)[shape].value.In(value);
  DEMIAN_ASSIGN_OR_RETURN(Head sh, ReadHead(shape_bytes, 0));
  if (sh.kind != Kind::kArray) return Status::Corrupt("numpy array shape is not an array");
  if (sh.length > 32) return Status::Corrupt("numpy array has more than 32 dimensions");
  size_t pos = sh.header_size;
  uint64_t product = 1;
  for (uint64_t k = 0; k < sh.length; ++k) {
    DEMIAN_ASSIGN_OR_RETURN(Head dim, ReadHead(shape_bytes, pos));
    auto d = DecodeInt(shape_bytes.substr(pos, dim.header_size));
    if (!d.ok() || *d < 0) return Status::Corrupt("numpy array shape holds a non-integer or negative dimension");
    if (*d != 0 && product > (uint64_t{1} << 62) / static_cast<uint64_t>(*d)) {
      return Status::Corrupt("numpy array shape is too large");
    }
    product *= static_cast<uint64_t>(*d);
    out.shape.push_back(*d);
    pos += dim.header_size;
  }
  if (product > out.data.size() / item || product * item != out.data.size()) {
    return Status::Corrupt("numpy array data holds " + std::to_string(out.data.size()) + " bytes, but shape and dtype " +
                           out.dtype + " need " + std::to_string(product) + " x " + std::to_string(item));
  }
  return out;
}

double NdArrayElement(const NdArrayView& a, int64_t i) {
  size_t item = DtypeItemSize(a.dtype);
  const unsigned char* p = reinterpret_cast<const unsigned char*>(a.data.data()) + i * item;
  // Assemble the value in host (little-endian) order; '>' means big-endian data.
  unsigned char buf[8] = {0};
  bool big = a.dtype[0] == '>';
  for (size_t k = 0; k < item; ++k) buf[k] = big ? p[item - 1 - k] : p[k];
  char kind = a.dtype[1];
  if (kind == 'b') return buf[0] != 0 ? 1.0 : 0.0;
  if (kind == 'f') {
    if (item == 4) { float f; std::memcpy(&f, buf, 4); return f; }
    if (item == 8) { double d; std::memcpy(&d, buf, 8); return d; }
    // float16: convert by hand (sign, 5-bit exponent, 10-bit mantissa).
    uint16_t h = static_cast<uint16_t>(buf[0] | (buf[1] << 8));
    int exp = (h >> 10) & 0x1f, mant = h & 0x3ff;
    double v = exp == 0 ? std::ldexp(mant, -24) : exp == 31 ? (mant ? NAN : INFINITY) : std::ldexp(mant | 0x400, exp - 25);
    return (h & 0x8000) ? -v : v;
  }
  uint64_t u = 0;
  std::memcpy(&u, buf, 8);
  if (kind == 'u') return static_cast<double>(u);
  // Signed: sign-extend from item bytes.
  if (item < 8 && (u >> (8 * item - 1)) & 1) u |= ~uint64_t{0} << (8 * item);
  return static_cast<double>(static_cast<int64_t>(u));
}

Result<double> DecodeScalar(std::string_view value) {
  DEMIAN_ASSIGN_OR_RETURN(Head h, ReadHead(value, 0));
  switch (h.kind) {
    case Kind::kBool: return h.b ? 1.0 : 0.0;
    case Kind::kUint: return static_cast<double>(h.u);
    case Kind::kInt: return static_cast<double>(h.i);
    case Kind::kFloat32: case Kind::kFloat64: return h.f;
    case Kind::kMap: break;
    default: return Status::Corrupt("expected a number or bool");
  }
  DEMIAN_ASSIGN_OR_RETURN(auto entries, ScanValueMap(value));
  if (FindKey(value, entries, "__npgeneric__") >= 0) {
    int data = FindKey(value, entries, "data");
    if (data < 0) return Status::Corrupt("numpy scalar lacks data");
    std::string_view inner = entries[data].value.In(value);
    DEMIAN_ASSIGN_OR_RETURN(Head ih, ReadHead(inner, 0));
    if (ih.kind == Kind::kMap) return Status::Corrupt("numpy scalar data is a map");
    return DecodeScalar(inner);
  }
  if (FindKey(value, entries, "__ndarray__") >= 0) {
    DEMIAN_ASSIGN_OR_RETURN(NdArrayView a, DecodeNdArray(value));
    double best = 0;
    int64_t n = a.elements();
    for (int64_t i = 0; i < n; ++i) {
      double v = NdArrayElement(a, i);
      if (i == 0 || v > best) best = v;
    }
    return best;
  }
  return Status::Corrupt("expected a number, bool or numpy scalar, got a map");
}

Result<Image> ImageFromNdArray(const NdArrayView& a) {
  if (a.dtype != "|u1") return Status::InvalidArgument("image array has dtype " + a.dtype + ", expected uint8 (|u1)");
  auto shape_text = [&] {
    std::string s = "[";
    for (size_t k = 0; k < a.shape.size(); ++k) s += (k ? "," : "") + std::to_string(a.shape[k]);
    return s + "]";
  };
  if (a.shape.size() != 3) return Status::InvalidArgument("image array has shape " + shape_text() + ", expected [H,W,3] or [3,H,W]");
  Image img;
  constexpr int64_t kMaxSide = 16384;
  if (a.shape[2] == 3 && a.shape[0] > 0 && a.shape[1] > 0 && a.shape[0] <= kMaxSide && a.shape[1] <= kMaxSide) {
    img.height = static_cast<int>(a.shape[0]);
    img.width = static_cast<int>(a.shape[1]);
    img.rgb.assign(a.data.begin(), a.data.end());
    return img;
  }
  if (a.shape[0] == 3 && a.shape[1] > 0 && a.shape[2] > 0 && a.shape[1] <= kMaxSide && a.shape[2] <= kMaxSide) {
    img.height = static_cast<int>(a.shape[1]);
    img.width = static_cast<int>(a.shape[2]);
    const size_t plane = static_cast<size_t>(img.width) * img.height;
    img.rgb.resize(plane * 3);
    const auto* src = reinterpret_cast<const uint8_t*>(a.data.data());
    for (size_t p = 0; p < plane; ++p) {
      for (int c = 0; c < 3; ++c) img.rgb[p * 3 + c] = src[c * plane + p];
    }
    return img;
  }
  return Status::InvalidArgument("image array has shape " + shape_text() + ", expected [H,W,3] or [3,H,W]");
}

void PackStr(Packer& packer, std::string_view s) {
  packer.pack_str(static_cast<uint32_t>(s.size()));
  packer.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

namespace {
void PackBinKey(Packer& packer, std::string_view k) {
  packer.pack_bin(static_cast<uint32_t>(k.size()));
  packer.pack_bin_body(k.data(), static_cast<uint32_t>(k.size()));
}
}  // namespace

void PackNdArray(Packer& packer, std::string_view dtype, const std::vector<int64_t>& shape, std::string_view data) {
  packer.pack_map(4);
  PackBinKey(packer, "__ndarray__");
  packer.pack_true();
  PackBinKey(packer, "data");
  packer.pack_bin(static_cast<uint32_t>(data.size()));
  packer.pack_bin_body(data.data(), static_cast<uint32_t>(data.size()));
  PackBinKey(packer, "dtype");
  PackStr(packer, dtype);
  PackBinKey(packer, "shape");
  packer.pack_array(static_cast<uint32_t>(shape.size()));
  for (int64_t d : shape) packer.pack_int64(d);
}

void PackNpFloat64(Packer& packer, double value) {
  packer.pack_map(3);
  PackBinKey(packer, "__npgeneric__");
  packer.pack_true();
  PackBinKey(packer, "data");
  packer.pack_double(value);
  PackBinKey(packer, "dtype");
  PackStr(packer, "<f8");
}

Result<RequestView> ParseRequest(std::string_view frame, std::string_view reset_key, const ScanLimits& limits) {
  RequestView r;
  DEMIAN_ASSIGN_OR_RETURN(r.entries, ScanMap(frame, limits));
  r.prompt_index = FindKey(frame, r.entries, "prompt");
  if (r.prompt_index >= 0) {
    auto p = DecodeStr(r.entries[r.prompt_index].value.In(frame));
    if (!p.ok()) return Status::Corrupt("observation key \"prompt\" must be a str");
    r.prompt = *p;
  }
  if (!reset_key.empty()) {
    r.reset_index = FindKey(frame, r.entries, reset_key);
    if (r.reset_index >= 0) {
      auto v = DecodeScalar(r.entries[r.reset_index].value.In(frame));
      if (!v.ok()) return Status::Corrupt("observation key \"" + std::string(reset_key) + "\" must be a bool or number");
      r.reset = *v != 0;
    }
  }
  return r;
}

size_t SplicedFrame::size() const {
  size_t n = 0;
  for (auto p : pieces_) n += p.size();
  return n;
}

std::string SplicedFrame::Flatten() const {
  std::string out;
  out.reserve(size());
  for (auto p : pieces_) out.append(p);
  return out;
}

void SplicedFrame::AddOwned(std::string bytes) {
  if (bytes.empty()) return;
  owned_.push_back(std::make_unique<std::string>(std::move(bytes)));
  pieces_.push_back(*owned_.back());
}

std::string EncodeMapHeader(size_t n) {
  std::string h;
  if (n < 16) {
    h.push_back(static_cast<char>(0x80 | n));
  } else if (n <= 0xffff) {
    h = {static_cast<char>(0xde), static_cast<char>(n >> 8), static_cast<char>(n & 0xff)};
  } else {
    h = {static_cast<char>(0xdf), static_cast<char>(n >> 24), static_cast<char>((n >> 16) & 0xff),
         static_cast<char>((n >> 8) & 0xff), static_cast<char>(n & 0xff)};
  }
  return h;
}

std::string EncodeStr(std::string_view s) {
  msgpack::sbuffer buf;
  Packer packer(buf);
  PackStr(packer, s);
  return std::string(buf.data(), buf.size());
}

SplicedFrame SpliceRequest(std::string_view frame, const RequestView& r, const std::optional<std::string>& new_prompt) {
  SplicedFrame out;
  const bool drop_reset = r.reset_index >= 0;
  const bool add_prompt = new_prompt && r.prompt_index < 0;
  if (!drop_reset && !new_prompt) {
    out.AddView(frame);
    return out;
  }
  size_t count = r.entries.size() - (drop_reset ? 1 : 0) + (add_prompt ? 1 : 0);
  const size_t body_start = r.entries.empty() ? frame.size() : r.entries.front().key.offset;
  std::string header = EncodeMapHeader(count);
  if (frame.substr(0, body_start) == header) {
    out.AddView(frame.substr(0, body_start));
  } else {
    out.AddOwned(std::move(header));
  }
  // Copy runs of unchanged entries as single views.
  size_t run_start = body_start;
  auto flush = [&](size_t until) {
    if (until > run_start) out.AddView(frame.substr(run_start, until - run_start));
  };
  for (size_t k = 0; k < r.entries.size(); ++k) {
    const MapEntry& e = r.entries[k];
    const size_t entry_end = e.value.offset + e.value.size;
    if (static_cast<int>(k) == r.reset_index) {
      flush(e.key.offset);
      run_start = entry_end;
    } else if (static_cast<int>(k) == r.prompt_index && new_prompt) {
      flush(e.value.offset);  // keeps the original key bytes
      out.AddOwned(EncodeStr(*new_prompt));
      run_start = entry_end;
    }
  }
  flush(frame.size());
  if (add_prompt) out.AddOwned(EncodeStr("prompt") + EncodeStr(*new_prompt));
  return out;
}

}  // namespace demian::serve
