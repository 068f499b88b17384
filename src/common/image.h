// image.h — an owned 8-bit RGB image, the unit frames travel in between dataset/, video/,
// backend/ and instruct/. Row-major, 3 bytes per pixel, no padding.
// Thread-safety: a value type.
#pragma once

#include <cstdint>
#include <vector>

namespace demian {

struct Image {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;  // width * height * 3 bytes

  bool empty() const { return rgb.empty(); }
  const uint8_t* pixel(int x, int y) const { return rgb.data() + (static_cast<size_t>(y) * width + x) * 3; }
};

}  // namespace demian
