// Crafted brick stores for tests: a store's bytes with header fields (and
// optionally index entries) patched and the CRCs resealed with zlib, so that a
// reader meets the field checks themselves, not a checksum mismatch.
#pragma once

#include <zlib.h>

#include <cstddef>
#include <cstring>
#include <functional>
#include <string>

#include "client/brick/brick_store.h"

namespace cvbar::testing_util {

// `bytes` (a whole store) with `header` applied to its FileHeader and
// `entries` (when given) to its index, then the index CRC (only when entries
// are patched: a patched level_count may point anywhere) and the header CRC
// recomputed.
inline std::string ResealedStore(std::string bytes, const std::function<void(FileHeader*)>& header,
                                 const std::function<void(BrickEntry*)>& entries = nullptr) {
  FileHeader h;
  std::memcpy(&h, bytes.data(), sizeof(h));
  if (entries) {
    auto* index = reinterpret_cast<BrickEntry*>(bytes.data() + h.index_offset);
    entries(index);
    const uInt levels_bytes = uInt(h.level_count * sizeof(LevelEntry));
    uLong crc = crc32(0, reinterpret_cast<const Bytef*>(bytes.data() + sizeof(h)), levels_bytes);
    crc =
        crc32(crc, reinterpret_cast<const Bytef*>(index), uInt(h.brick_count * sizeof(BrickEntry)));
    h.index_crc = uint32_t(crc);
  }
  header(&h);
  h.header_crc =
      uint32_t(crc32(0, reinterpret_cast<const Bytef*>(&h), offsetof(FileHeader, header_crc)));
  std::memcpy(bytes.data(), &h, sizeof(h));
  return bytes;
}

}  // namespace cvbar::testing_util
