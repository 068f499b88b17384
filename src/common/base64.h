// base64.h — RFC 4648 Base64 (the standard alphabet, '=' padding), the one implementation in the
// tree: data: URLs of the frames sent to VLMs (backend/, serve/) and Zarr fill values (dataset/).
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <string_view>

#include "common/status.h"

namespace demian {

// The padded Base64 text of `bytes`.
std::string Base64Encode(std::string_view bytes);

enum class Base64Padding {
  kLenient,  // decoding stops at the first '='; missing padding is accepted (Zarr fill values)
  kStrict,   // length a multiple of 4, '=' only as the last one or two characters (what a
             // client must send in a data: URL; the fake VLM server checks it)
};

// The bytes of Base64 `text`. Errors: kCorrupt "<where>: not base64" for a character outside
// the alphabet (before the first '=' when lenient) or, when strict, a length or padding that
// breaks the rule above.
Result<std::string> Base64Decode(std::string_view text, Base64Padding padding = Base64Padding::kLenient,
                                 std::string_view where = "base64");

}  // namespace demian
