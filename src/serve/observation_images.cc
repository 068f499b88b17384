#include "serve/observation_images.h"

#include <optional>

namespace demian::serve {

namespace {

// Finds `key` in a map; "a/b" also matches key "b" inside the map at key "a".
std::optional<std::string_view> LookupPath(std::string_view bytes, const std::vector<MapEntry>& entries,
                                           const std::string& key, int depth) {
  int idx = FindKey(bytes, entries, key);
  if (idx >= 0) return entries[idx].value.In(bytes);
  if (depth > 4) return std::nullopt;
  for (size_t slash = key.find('/'); slash != std::string::npos; slash = key.find('/', slash + 1)) {
    int outer = FindKey(bytes, entries, key.substr(0, slash));
    if (outer < 0) continue;
    std::string_view v = entries[outer].value.In(bytes);
    auto inner = ScanMap(v);
    if (!inner.ok()) continue;
    if (auto found = LookupPath(v, *inner, key.substr(slash + 1), depth + 1)) return found;
  }
  return std::nullopt;
}

}  // namespace

std::vector<Image> ObservationImages(std::string_view frame, const std::vector<MapEntry>& entries,
                                     const std::vector<std::string>& keys,
                                     const std::function<void(const std::string&)>& warn) {
  std::vector<Image> images;
  auto say = [&](const std::string& msg) {
    if (warn) warn(msg);
  };
  auto add = [&](std::string_view value, const std::string& key, bool quiet) {
    auto arr = DecodeNdArray(value);
    if (!arr.ok()) {
      if (!quiet) say("image key \"" + key + "\": " + arr.status().message());
      return;
    }
    auto img = ImageFromNdArray(*arr);
    if (!img.ok()) {
      if (!quiet) say("image key \"" + key + "\": " + img.status().message());
      return;
    }
    images.push_back(std::move(img).value());
  };
  if (!keys.empty()) {
    for (const auto& key : keys) {
      auto value = LookupPath(frame, entries, key, 0);
      if (!value) {
        say("image key \"" + key + "\" is not in the observation");
        continue;
      }
      add(*value, key, false);
    }
    return images;
  }
  // Automatic: uint8 arrays shaped like images, top level first, then one nested level
  // (ALOHA-style {"images": {"cam_high": ...}}), at most three.
  for (const auto& e : entries) {
    if (images.size() >= 3) break;
    std::string_view v = e.value.In(frame);
    auto inner = ScanMap(v);
    if (!inner.ok()) continue;
    if (FindKey(v, *inner, "__ndarray__") >= 0) {
      add(v, std::string(e.key_text.value_or("?")), true);
      continue;
    }
    for (const auto& ie : *inner) {
      if (images.size() >= 3) break;
      add(ie.value.In(v), std::string(ie.key_text.value_or("?")), true);
    }
  }
  return images;
}

}  // namespace demian::serve
