#include "dataset/mp4_probe.h"

#include <cstdint>
#include <fstream>
#include <optional>
#include <vector>

namespace demian::dataset {
namespace {

constexpr uint64_t kMaxMoovBytes = 64u << 20;

uint32_t Be32(std::string_view b, size_t at) {
  return (uint32_t(uint8_t(b[at])) << 24) | (uint32_t(uint8_t(b[at + 1])) << 16) | (uint32_t(uint8_t(b[at + 2])) << 8) |
         uint32_t(uint8_t(b[at + 3]));
}
uint64_t Be64(std::string_view b, size_t at) { return (uint64_t(Be32(b, at)) << 32) | Be32(b, at + 4); }

struct Box {
  std::string_view type;
  std::string_view payload;
};

// The child boxes of `data`, in order; nullopt when a header is truncated or a size overruns.
std::optional<std::vector<Box>> Children(std::string_view data) {
  std::vector<Box> out;
  size_t at = 0;
  while (at < data.size()) {
    if (data.size() - at < 8) return std::nullopt;
    uint64_t size = Be32(data, at);
    size_t header = 8;
    if (size == 1) {
      if (data.size() - at < 16) return std::nullopt;
      size = Be64(data, at + 8);
      header = 16;
    } else if (size == 0) {
      size = data.size() - at;
    }
    if (size < header || size > data.size() - at) return std::nullopt;
    out.push_back({data.substr(at + 4, 4), data.substr(at + header, static_cast<size_t>(size) - header)});
    at += static_cast<size_t>(size);
    if (out.size() > 100000) return std::nullopt;
  }
  return out;
}

std::optional<std::string_view> Find(std::string_view data, std::string_view type) {
  auto kids = Children(data);
  if (!kids) return std::nullopt;
  for (const Box& b : *kids) {
    if (b.type == type) return b.payload;
  }
  return std::nullopt;
}

std::string CodecName(std::string_view fourcc) {
  if (fourcc == "avc1" || fourcc == "avc3") return "h264";
  if (fourcc == "hvc1" || fourcc == "hev1") return "hevc";
  if (fourcc == "av01") return "av1";
  if (fourcc == "vp09") return "vp9";
  if (fourcc == "mp4v") return "mpeg4";
  std::string out;
  for (char c : fourcc) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  return out;
}

}  // namespace

Result<Mp4VideoInfo> ParseMoov(std::string_view moov) {
  auto traks = Children(moov);
  if (!traks) return Status::Corrupt("moov: truncated box");
  for (const Box& trak : *traks) {
    if (trak.type != "trak") continue;
    auto mdia = Find(trak.payload, "mdia");
    if (!mdia) continue;
    auto hdlr = Find(*mdia, "hdlr");  // version/flags 4, pre_defined 4, handler_type 4
    if (!hdlr || hdlr->size() < 12 || hdlr->substr(8, 4) != "vide") continue;
    Mp4VideoInfo info;
    if (auto tkhd = Find(trak.payload, "tkhd"); tkhd && !tkhd->empty()) {
      // Version 0: 4 + 4 + 4 + 4 + 4 + 4 + 8 + 2 + 2 + 2 + 2 + 36 = 76 bytes before the 16.16
      // width and height; version 1 has 12 more (64-bit times and duration).
      size_t at = uint8_t((*tkhd)[0]) == 1 ? 88 : 76;
      if (tkhd->size() >= at + 8) {
        info.width = static_cast<int>(Be32(*tkhd, at) >> 16);
        info.height = static_cast<int>(Be32(*tkhd, at + 4) >> 16);
      }
    }
    std::optional<std::string_view> stsd;
    if (auto minf = Find(*mdia, "minf")) {
      if (auto stbl = Find(*minf, "stbl")) stsd = Find(*stbl, "stsd");
    }
    // stsd: version/flags 4, entry_count 4, then the first sample entry box (size, type).
    if (stsd && stsd->size() >= 16 && Be32(*stsd, 4) > 0) info.codec = CodecName(stsd->substr(12, 4));
    if (info.codec.empty() && info.width == 0) return Status::Corrupt("video track without tkhd size or stsd entry");
    return info;
  }
  return Status::Corrupt("no video track");
}

Result<Mp4VideoInfo> ProbeMp4(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open");
  in.seekg(0, std::ios::end);
  const uint64_t file_size = static_cast<uint64_t>(in.tellg());
  uint64_t at = 0;
  for (int boxes = 0; at + 8 <= file_size && boxes < 10000; ++boxes) {
    char h[16];
    in.seekg(static_cast<std::streamoff>(at));
    if (!in.read(h, 8)) break;
    std::string_view head(h, 8);
    uint64_t size = Be32(head, 0);
    uint64_t header = 8;
    if (size == 1) {
      if (!in.read(h + 8, 8)) break;
      size = Be64(std::string_view(h, 16), 8);
      header = 16;
    } else if (size == 0) {
      size = file_size - at;
    }
    if (size < header || size > file_size - at)
      return Status::Corrupt(path + ": mp4 box at byte " + std::to_string(at) + " overruns the file");
    if (head.substr(4, 4) == "moov") {
      if (size - header > kMaxMoovBytes) return Status::Corrupt(path + ": moov box larger than 64 MiB");
      std::string moov(static_cast<size_t>(size - header), '\0');
      if (!in.read(moov.data(), static_cast<std::streamsize>(moov.size())))
        return Status::Corrupt(path + ": truncated moov");
      auto info = ParseMoov(moov);
      if (!info.ok()) return info.status().WithContext(path);
      return info;
    }
    at += size;
  }
  return Status::Corrupt(path + ": no moov box (not an mp4, or truncated)");
}

}  // namespace demian::dataset
