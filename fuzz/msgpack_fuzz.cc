// Fuzz target: an untrusted websocket frame as `demian serve` reads it — the observation parse,
// the values the proxy decodes (prompt, reset flag, done-flags, images, action horizons) and the
// splice that rewrites the prompt. Must never crash, hang or read out of bounds; a splice of a
// valid frame must itself be a valid frame with the same number of entries.
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "serve/openpi_codec.h"

using namespace demian::serve;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string_view frame(reinterpret_cast<const char*>(data), size);
  auto request = ParseRequest(frame);
  if (!request.ok()) return 0;
  for (const auto& e : request->entries) {
    std::string_view v = e.value.In(frame);
    (void)DecodeScalar(v);
    (void)DecodeStr(v);
    auto arr = DecodeNdArray(v);
    if (arr.ok()) {
      if (arr->elements() > 0) (void)NdArrayElement(*arr, arr->elements() - 1);
      (void)ImageFromNdArray(*arr);
    }
  }
  std::string spliced = SpliceRequest(frame, *request, std::string("pick up the cube Reach down.")).Flatten();
  auto again = ScanMap(spliced);
  if (!again.ok()) std::abort();
  size_t expected = request->entries.size() - (request->reset_index >= 0 ? 1 : 0) + (request->prompt_index < 0 ? 1 : 0);
  if (again->size() != expected) std::abort();
  return 0;
}
