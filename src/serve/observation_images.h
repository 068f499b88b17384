// observation_images.h — the frames the instructor sees, picked out of one openpi observation
// (a msgpack map, read in place with openpi_codec.h).
//
// With `keys` (--image-keys): the value at each key, in order; "a/b" also finds key "b" inside
// the map at key "a" (up to four levels). A key that is missing, or a value that is not an
// image array, is skipped and reported through `warn`. Without keys: the first three uint8
// arrays shaped like images ([H,W,3] or [3,H,W]), top level first, then one nested map level
// (ALOHA-style {"images": {"cam_high": ...}}); what is not an image is skipped silently.
//
// Thread-safety: a pure function over caller-owned bytes (the images are copies).
#pragma once

#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "common/image.h"
#include "serve/openpi_codec.h"

namespace demian::serve {

// `entries`: ScanMap(frame). `warn` may be null.
std::vector<Image> ObservationImages(std::string_view frame, const std::vector<MapEntry>& entries,
                                     const std::vector<std::string>& keys,
                                     const std::function<void(const std::string&)>& warn);

}  // namespace demian::serve
