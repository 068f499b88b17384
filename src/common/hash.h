// hash.h — content hashes used for identifiers and prompt fingerprints.
// Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace demian {

// 64-bit FNV-1a.
uint64_t Fnv1a64(std::string_view data, uint64_t seed = 14695981039346656037ULL);
// Lower-case hex SHA-256 of `data` (FIPS 180-4).
std::string Sha256Hex(std::string_view data);
// 16 lower-case hex digits.
std::string Hex64(uint64_t v);

}  // namespace demian
