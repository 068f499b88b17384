// mp4_probe_fuzz — libFuzzer target for the mp4 box walk (dataset/mp4_probe.h): a camera file
// beside a dataset is untrusted and must never make the probe crash, hang or read out of
// bounds. The input is a moov payload. Invariant: a success names a codec or a size.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "dataset/mp4_probe.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto info = demian::dataset::ParseMoov(std::string_view(reinterpret_cast<const char*>(data), size));
  if (info.ok() && info->codec.empty() && info->width == 0) std::abort();
  return 0;
}
