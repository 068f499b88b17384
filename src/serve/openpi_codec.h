// openpi_codec.h — the bytes openpi policy servers and clients exchange, read without copying.
//
// openpi speaks plain websocket, one binary frame per message: a msgpack map (the observation,
// or the reply with "actions"). numpy arrays travel as 4-entry maps whose keys are msgpack BIN
// (`__ndarray__` -> true, `data` -> raw C-order bytes, `dtype` -> numpy dtype string such as
// "<f4" or "|u1", `shape` -> int array); numpy scalars as `__npgeneric__` maps with `data` and
// `dtype`. Readers here accept str or bin keys, as openpi's own unpacker does.
//
// The proxy must forward every request unchanged except its "prompt", so this file does not
// build a document tree: ScanMap validates a whole frame and returns the byte span of every
// top-level key and value, the few values the proxy looks at are decoded from their spans, and
// SpliceRequest assembles the forwarded frame from the original spans plus the re-encoded
// prompt entry. Unknown keys and arrays therefore pass through byte-for-byte.
//
// Everything here works on untrusted bytes: sizes and nesting are bounded (ScanLimits), and a
// malformed frame yields Status::Corrupt naming what is wrong and where, never a crash.
// Depends only on common/status and msgpack-cxx (for encoding), so the fuzz target can build it.
//
// Thread-safety: free functions on caller-owned bytes; views returned point into those bytes
// and are valid only while they live.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <msgpack.hpp>

#include "common/image.h"
#include "common/status.h"

namespace demian::serve {

// A byte range [offset, offset + size) inside a frame.
struct Span {
  size_t offset = 0;
  size_t size = 0;
  std::string_view In(std::string_view frame) const { return frame.substr(offset, size); }
};

struct ScanLimits {
  int max_depth = 64;             // nesting of arrays/maps below the top-level map
  size_t max_items = 1u << 24;    // total array elements + map entries in one frame
};

// One top-level entry of a msgpack map.
struct MapEntry {
  Span key;     // encoded key (header + payload)
  Span value;   // encoded value (header + payload)
  // The key's text when it is a msgpack str or bin; nullopt for other key types (ints, ...).
  std::optional<std::string_view> key_text;
};

// Validates that `frame` is exactly one well-formed msgpack map (no trailing bytes) and
// returns its top-level entries in order. Errors: Corrupt (truncated, reserved byte 0xc1,
// not a map, trailing bytes, nesting or item count over `limits`).
Result<std::vector<MapEntry>> ScanMap(std::string_view frame, const ScanLimits& limits = {});

// Returns the index of the first entry whose key text equals `key`, or -1.
int FindKey(std::string_view frame, const std::vector<MapEntry>& entries, std::string_view key);

// --- decoding single values (each takes the encoded bytes of one value) -----------------------

// A msgpack str. Errors: Corrupt when the value is another type.
Result<std::string_view> DecodeStr(std::string_view value);

// A numpy array as the openpi protocol sends it; `data` points into the frame.
struct NdArrayView {
  std::string dtype;            // e.g. "<f4", "|u1", "|b1"
  std::vector<int64_t> shape;
  std::string_view data;        // exactly product(shape) * itemsize bytes
  int64_t elements() const;
};

// Decodes an `__ndarray__` map. Errors: Corrupt when the value is not such a map, a field is
// missing or mistyped, the dtype is not a fixed-size numeric/bool dtype, or `data` does not hold
// product(shape) * itemsize bytes.
Result<NdArrayView> DecodeNdArray(std::string_view value);

// Bytes per element of a numpy dtype string ("<f4" -> 4), or 0 for a dtype not supported here.
size_t DtypeItemSize(std::string_view dtype);

// Reads element `i` of a numeric/bool array as a double. Precondition: i < elements().
double NdArrayElement(const NdArrayView& array, int64_t i);

// A scalar the proxy may need as a trigger or done-flag: msgpack bool/int/float, a numpy scalar
// (`__npgeneric__`), or a numeric/bool ndarray (its maximum element; an empty array is 0).
// Errors: Corrupt for strings, nil, maps of other shapes, and so on.
Result<double> DecodeScalar(std::string_view value);

// An RGB image from a uint8 array shaped [H, W, 3] or [3, H, W] (transposed to row-major RGB).
// Errors: InvalidArgument for another dtype or shape, naming them.
Result<Image> ImageFromNdArray(const NdArrayView& array);

// --- encoding (for the fake server, the robot client and tests) -------------------------------

using Packer = msgpack::packer<msgpack::sbuffer>;

// Packs a numpy array exactly as openpi's msgpack_numpy does (bin keys, that key order).
void PackNdArray(Packer& packer, std::string_view dtype, const std::vector<int64_t>& shape,
                 std::string_view data);
// Packs a numpy scalar (`__npgeneric__`) holding a float64.
void PackNpFloat64(Packer& packer, double value);
void PackStr(Packer& packer, std::string_view s);

// --- requests ---------------------------------------------------------------------------------

// The parts of an observation frame the proxy reads; spans point into the frame.
struct RequestView {
  std::vector<MapEntry> entries;
  int prompt_index = -1;   // entry index of "prompt", -1 when absent
  std::string_view prompt; // its text (empty when absent)
  int reset_index = -1;    // entry index of the reset key, -1 when absent
  bool reset = false;      // the reset key was present with a truthy value
};

// Scans an observation frame. Errors: Corrupt for a malformed frame, a "prompt" that is not a
// str, or a reset key whose value is not a bool/number.
Result<RequestView> ParseRequest(std::string_view frame, std::string_view reset_key = "demian/reset",
                                 const ScanLimits& limits = {});

// A frame assembled from pieces: views into the original frame plus bytes it owns. Writing the
// pieces in order (scatter/gather) sends the frame without copying the unchanged parts.
class SplicedFrame {
 public:
  SplicedFrame() = default;
  SplicedFrame(SplicedFrame&&) = default;
  SplicedFrame& operator=(SplicedFrame&&) = default;

  const std::vector<std::string_view>& pieces() const { return pieces_; }
  size_t size() const;
  std::string Flatten() const;

  void AddView(std::string_view v) { if (!v.empty()) pieces_.push_back(v); }
  void AddOwned(std::string bytes);

 private:
  std::vector<std::unique_ptr<std::string>> owned_;  // stable addresses for the views
  std::vector<std::string_view> pieces_;
};

// Builds the frame to forward upstream: the original bytes with the reset entry removed and, when
// `new_prompt` is set, the "prompt" value replaced by it (a "prompt" entry is added when the
// request had none). Only the map header and the prompt entry are re-encoded.
SplicedFrame SpliceRequest(std::string_view frame, const RequestView& request,
                           const std::optional<std::string>& new_prompt);

// The encoded msgpack map header for `n` entries (fixmap, map16 or map32).
std::string EncodeMapHeader(size_t n);
// The encoded msgpack str.
std::string EncodeStr(std::string_view s);

}  // namespace demian::serve
