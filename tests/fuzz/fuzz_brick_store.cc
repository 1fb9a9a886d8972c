// fuzz_brick_store: BrickStore::Open and ReadBrick on hostile store files.
//
// Open takes a path and mmaps it, so each input goes to a memfd opened as
// /proc/self/fd/N. Twice: as it is, and resealed: file_bytes, each payload's
// checksum (where its entry places it inside the input), the index CRC and
// the header CRC recomputed, so mutations get past the checksums to the field
// checks and the decoders. When Open succeeds every brick is read and the
// payload checksums verified. Invariants:
//   - no crash, sanitizer report, leak, or CVBAR_CHECK;
//   - every failure names the file (its message starts with the path);
//   - an opened store's volume frame passes CheckBrickVolumeFrame (what the
//     renderer takes as it is: issue 16 item 6);
//   - a brick reads as exactly brick_raw_bytes() or fails naming the brick.
#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "client/brick/brick_store.h"
#include "tests/fuzz/fuzz_util.h"

namespace cvbar::fuzz {
namespace {

struct StoreFile {
  int fd = -1;
  std::string path;
};

StoreFile& TheFile() {
  static StoreFile f = [] {
    StoreFile f;
    f.fd = memfd_create("fuzz_brick_store", MFD_CLOEXEC);
    FUZZ_ASSERT(f.fd >= 0, "memfd_create failed");
    f.path = "/proc/self/fd/" + std::to_string(f.fd);
    return f;
  }();
  return f;
}

void Put(const StoreFile& f, const uint8_t* data, size_t size) {
  FUZZ_ASSERT(ftruncate(f.fd, 0) == 0, "ftruncate failed");
  size_t done = 0;
  while (done < size) {
    const ssize_t n = pwrite(f.fd, data + done, size - done, off_t(done));
    FUZZ_ASSERT(n > 0, "pwrite failed");
    done += size_t(n);
  }
}

bool Names(const Status& s, const std::string& path) { return s.message().rfind(path, 0) == 0; }

// The input with every checksum made to agree with the bytes it covers, as
// far as the input's own offsets and counts place them inside it.
std::vector<uint8_t> Reseal(const uint8_t* data, size_t size) {
  std::vector<uint8_t> b(data, data + size);
  if (size < sizeof(FileHeader)) return b;
  FileHeader h;
  std::memcpy(&h, b.data(), sizeof(h));
  h.file_bytes = size;
  const uint64_t levels_end = sizeof(FileHeader) + uint64_t(h.level_count) * sizeof(LevelEntry);
  const bool index_fits = h.level_count <= size && levels_end <= size && h.index_offset <= size &&
                          h.brick_count <= (size - h.index_offset) / sizeof(BrickEntry);
  if (index_fits) {
    auto* entries = b.data() + h.index_offset;
    for (uint64_t i = 0; i < h.brick_count; ++i) {
      BrickEntry e;
      std::memcpy(&e, entries + i * sizeof(e), sizeof(e));
      if (e.offset <= size && e.compressed_bytes <= size - e.offset) {
        e.checksum = BrickCrc32(b.data() + e.offset, e.compressed_bytes);
        std::memcpy(entries + i * sizeof(e), &e, sizeof(e));
      }
    }
    uint32_t crc = BrickCrc32(b.data() + sizeof(FileHeader), levels_end - sizeof(FileHeader));
    h.index_crc = BrickCrc32(entries, h.brick_count * sizeof(BrickEntry), crc);
  }
  h.header_crc = BrickCrc32(&h, offsetof(FileHeader, header_crc));
  std::memcpy(b.data(), &h, sizeof(h));
  return b;
}

void OpenAndReadAll(const uint8_t* data, size_t size) {
  const StoreFile& f = TheFile();
  Put(f, data, size);
  Result<std::unique_ptr<BrickStore>> opened = BrickStore::Open(f.path);
  if (!opened.ok()) {
    FUZZ_ASSERT(Names(opened.status(), f.path), "Open failed without naming the file: %s",
                opened.status().message().c_str());
    return;
  }
  const BrickStore& s = **opened;
  const FileHeader& h = s.header();
  const Status frame =
      CheckBrickVolumeFrame(h.spacing_m, h.ras_from_index, h.window_low, h.window_high);
  FUZZ_ASSERT(frame.ok(), "opened a store with an unusable frame: %s", frame.message().c_str());
  std::vector<uint8_t> voxels;
  for (uint64_t i = 0; i < s.brick_count(); ++i) {
    const BrickEntry& e = s.entry(i);
    const Status st = s.ReadBrick(e.level, int(e.x), int(e.y), int(e.z), &voxels);
    if (st.ok()) {
      FUZZ_ASSERT(voxels.size() == s.brick_raw_bytes(), "brick %llu: %zu bytes",
                  static_cast<unsigned long long>(i), voxels.size());
    } else {
      FUZZ_ASSERT(Names(st, f.path + ": brick (level "), "ReadBrick: %s", st.message().c_str());
    }
  }
  FUZZ_ASSERT(s.ReadBrick(0, -1, 0, 0, &voxels).code() == StatusCode::kOutOfRange,
              "a brick outside the grid was read");
  FUZZ_ASSERT(s.Info(s.level_count(), 0, 0, 0) == nullptr, "Info past the last level");
  const Status verified = s.VerifyChecksums();
  if (!verified.ok()) FUZZ_ASSERT(Names(verified, f.path), "%s", verified.message().c_str());
}

}  // namespace
}  // namespace cvbar::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cvbar::fuzz;
  OpenAndReadAll(data, size);
  const std::vector<uint8_t> resealed = Reseal(data, size);
  OpenAndReadAll(resealed.data(), resealed.size());
  return 0;
}
