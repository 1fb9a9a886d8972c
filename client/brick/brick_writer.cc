// The brick store writer (brick_writer.h): the options, the store's header
// and level table around the pyramid (brick_pyramid.cc), and the atomic
// commit: the temporary file, its read-back check, the rename, and the
// signal handler that never leaves the temporary behind.
#include "client/brick/brick_writer.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <random>

#include "client/brick/brick_pyramid.h"
#include "server/base/file_util.h"

namespace cvbar {

Status BrickWriterOptions::Check() const {
  if (brick_edge < 4 || brick_edge > 512 || !std::has_single_bit(unsigned(brick_edge))) {
    return InvalidArgument("brick_edge: " + std::to_string(brick_edge) +
                           " is not a power of 2 in [4, 512]");
  }
  if (zstd_level < 1 || zstd_level > 19) {
    return InvalidArgument("zstd_level: " + std::to_string(zstd_level) + " is not in [1, 19]");
  }
  if (!(black >= 0 && black <= 1)) return InvalidArgument("black: must be in [0, 1]");
  if (!(white >= 0 && white <= 1)) return InvalidArgument("white: must be in [0, 1]");
  if (black > white) return InvalidArgument("black: must be <= white");
  return OkStatus();
}

// ---- Writer.

std::string BrickWriteStats::Summary() const {
  char buf[256];
  std::string levels;
  for (int64_t n : bricks_per_level) levels += " " + std::to_string(n);
  std::snprintf(buf, sizeof(buf),
                ", black %lld (empty %lld), white %lld, ratio %.2f (raw %.1f MB -> %.1f MB), "
                "file %.1f MB, peak buffers %.1f MB, %.2f s",
                static_cast<long long>(black), static_cast<long long>(empty),
                static_cast<long long>(white),
                payload_bytes ? double(raw_bytes) / double(payload_bytes) : 0.0, raw_bytes / 1e6,
                payload_bytes / 1e6, file_bytes / 1e6, peak_buffer_bytes / 1e6, seconds);
  return "bricks per level" + levels + buf;
}

namespace {

using brick_internal::Accounting;
using brick_internal::AlignUp;
using brick_internal::Output;
using brick_internal::Progress;
using brick_internal::PWriteAll;
using brick_internal::WriteLevels;

std::string TempName(const std::string& path) {
  std::random_device rd;
  char buf[20];
  std::snprintf(buf, sizeof(buf), "%08x%08x", rd(), rd());
  return path + ".tmp." + buf;
}

// ---- The temporary, and the signals that must not leave it behind.

// The slot the signal handler reads: the temporary of the one write that
// claimed it, and the line to print. Written only while `armed` is 0 (a
// compiler fence on each side), so the handler never sees half a path.
struct SignalSlot {
  std::atomic<bool> installed{false}, claimed{false};
  volatile sig_atomic_t armed = 0;
  char temp[4096] = {};
  char message[4096 + 64] = {};
  size_t message_bytes = 0;
  std::string prefix;  // "cvbar-brick: ", set once by the installer
};
SignalSlot g_slot;

// Async-signal-safe: unlink, write, signal and raise only.
extern "C" void RemoveTemporaryAndReraise(int sig) {
  const int saved = errno;
  if (g_slot.armed) {
    unlink(g_slot.temp);
    (void)!write(STDERR_FILENO, g_slot.message, g_slot.message_bytes);
  }
  signal(sig, SIG_DFL);
  raise(sig);  // pending until the handler returns: then the default action
  errno = saved;
}

// Owns the temporary: closed and removed on every way out (error return,
// exception, signal when InstallBrickSignalCleanup ran) unless Commit()
// renamed it over the output.
class TempFile {
 public:
  explicit TempFile(const std::string& path) : path_(TempName(path)) {
    const std::string line = g_slot.prefix + path + ": interrupted, not written\n";
    // Armed before the file exists, so no signal falls between create and arm.
    if (g_slot.installed && path_.size() < sizeof(g_slot.temp) &&
        line.size() < sizeof(g_slot.message) && !g_slot.claimed.exchange(true)) {
      g_slot.armed = 0;
      std::atomic_signal_fence(std::memory_order_seq_cst);
      std::memcpy(g_slot.temp, path_.c_str(), path_.size() + 1);
      std::memcpy(g_slot.message, line.data(), line.size());
      g_slot.message_bytes = line.size();
      std::atomic_signal_fence(std::memory_order_seq_cst);
      g_slot.armed = 1;
      slot_ = true;
    }
    fd_ = open(path_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0666);
    errno_ = errno;
  }
  ~TempFile() {
    Close();
    if (!committed_) unlink(path_.c_str());
    Disarm();
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;

  int fd() const { return fd_; }
  int open_errno() const { return errno_; }
  const std::string& path() const { return path_; }
  void Close() {
    if (fd_ >= 0) close(fd_);
    fd_ = -1;
  }
  // Renames it over `to` and fsyncs the folder (the rename is durable).
  Status Commit(const std::string& to) {
    Close();
    if (rename(path_.c_str(), to.c_str()) != 0) {
      return Unavailable(to + ": rename: " + std::strerror(errno));
    }
    committed_ = true;
    Disarm();  // after the rename: a signal in between unlinks a name that is gone
    return SyncFolderAfterRename(to);
  }

 private:
  void Disarm() {
    if (!slot_) return;
    g_slot.armed = 0;
    std::atomic_signal_fence(std::memory_order_seq_cst);
    g_slot.claimed = false;
    slot_ = false;
  }
  std::string path_;
  int fd_ = -1, errno_ = 0;
  bool committed_ = false, slot_ = false;
};

Result<BrickWriteStats> WriteStore(SliceSource& source, const std::string& path,
                                   const BrickWriterOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  const SliceSource::Meta& m = source.meta();
  for (int a = 0; a < 3; ++a) {
    if (m.dims[a] < 1 || m.dims[a] > (1 << 24)) {
      return InvalidArgument(m.name + ": dims[" + std::to_string(a) +
                             "]: " + std::to_string(m.dims[a]) + " is not in [1, 2^24]");
    }
  }
  BrickWriteStats stats;
  Accounting acct;
  Output out;
  out.name = path;
  out.options = options;
  out.type = m.type;
  out.stats = &stats;
  out.acct = &acct;
  const int n = options.brick_edge;
  uint64_t brick_count = 0;
  for (const auto& d : BrickLevelDims(m.dims, n)) {
    LevelEntry le{};
    for (int a = 0; a < 3; ++a) {
      le.dims[a] = d[a];
      le.grid[a] = (d[a] + n - 1) / n;
    }
    le.first_brick = brick_count;
    brick_count += uint64_t(le.grid[0]) * uint64_t(le.grid[1]) * uint64_t(le.grid[2]);
    out.levels.push_back(le);
  }
  stats.bricks_per_level.assign(out.levels.size(), 0);

  FileHeader h{};
  std::memcpy(h.magic, kBrickStoreMagic, 4);
  h.version = kBrickStoreVersion;
  h.header_bytes = sizeof(FileHeader);
  h.voxel_type = uint32_t(m.type);
  for (int a = 0; a < 3; ++a) {
    h.dims[a] = m.dims[a];
    h.spacing_m[a] = m.spacing_m[a];
    for (int b = 0; b < 3; ++b) h.ras_from_index[3 * a + b] = m.ras_from_index(a, b);
  }
  h.brick_edge = uint32_t(n);
  h.border = 1;
  h.level_count = uint32_t(out.levels.size());
  h.window_low = m.window_low;
  h.window_high = m.window_high;
  h.anatomical = m.anatomical ? 1 : 0;
  h.entry_bytes = sizeof(BrickEntry);
  h.brick_count = brick_count;
  h.index_offset = AlignUp(sizeof(FileHeader) + out.levels.size() * sizeof(LevelEntry), 64);
  h.payload_offset =
      AlignUp(h.index_offset + brick_count * sizeof(BrickEntry), kBrickPayloadAlignment);
  h.black_limit = float(options.black);
  h.white_limit = float(options.white);
  h.payload_alignment = kBrickPayloadAlignment;
  out.index_offset = h.index_offset;
  out.payload_end = h.payload_offset;

  // What Open() will check of the frame, refused before any voxel is read.
  if (Status frame =
          CheckBrickVolumeFrame(h.spacing_m, h.ras_from_index, h.window_low, h.window_high);
      !frame.ok()) {
    return InvalidArgument(m.name + ": " + frame.message());
  }

  TempFile temp(path);
  if (temp.fd() < 0) {
    const int err = temp.open_errno();
    return Status(err == ENOENT   ? StatusCode::kNotFound
                  : err == EACCES ? StatusCode::kPermissionDenied
                                  : StatusCode::kUnavailable,
                  path + ": cannot create: " + std::strerror(err));
  }
  out.path = temp.path();
  out.fd = temp.fd();
  // From here on every way out (error, exception) ends in ~TempFile: removed.
  const uint64_t total = uint64_t(m.dims[0]) * uint64_t(m.dims[1]) * uint64_t(m.dims[2]) *
                         uint64_t(BrickVoxelBytes(m.type));
  Progress progress(options.progress, total);
  Status st = m.type == BrickVoxelType::kU16 ? WriteLevels<uint16_t>(source, out, progress)
                                             : WriteLevels<uint8_t>(source, out, progress);
  if (!st.ok()) return st;
  progress.Update(total, /*last=*/true);
  stats.peak_buffer_bytes = acct.peak;

  // Level table, then the index CRC over it and the entries read back.
  const size_t levels_bytes = out.levels.size() * sizeof(LevelEntry);
  st = PWriteAll(out.fd, out.levels.data(), levels_bytes, sizeof(FileHeader), path);
  if (!st.ok()) return st;
  uint32_t crc = BrickCrc32(out.levels.data(), levels_bytes);
  {
    std::vector<uint8_t> chunk(1 << 20);
    const uint64_t index_bytes = brick_count * sizeof(BrickEntry);
    for (uint64_t done = 0; done < index_bytes;) {
      const size_t want = size_t(std::min<uint64_t>(chunk.size(), index_bytes - done));
      const ssize_t got = pread(out.fd, chunk.data(), want, off_t(h.index_offset + done));
      if (got != ssize_t(want)) return DataLoss(path + ": reading the index back failed");
      crc = BrickCrc32(chunk.data(), want, crc);
      done += want;
    }
  }
  h.index_crc = crc;
  h.file_bytes = out.payload_end;
  h.header_crc = BrickCrc32(&h, offsetof(FileHeader, header_crc));
  st = PWriteAll(out.fd, &h, sizeof(h), 0, path);
  if (!st.ok()) return st;
  if (ftruncate(out.fd, off_t(h.file_bytes)) != 0 || fsync(out.fd) != 0) {
    return DataLoss(path + ": " + std::strerror(errno));
  }
  // Read back with the real reader: header, index and every checksum.
  {
    Result<std::unique_ptr<BrickStore>> back = BrickStore::Open(out.path);
    if (!back.ok()) return DataLoss(path + ": not replaced: " + back.status().message());
    st = (*back)->VerifyChecksums();
    if (!st.ok()) return DataLoss(path + ": not replaced: " + st.message());
  }
  CVBAR_RETURN_IF_ERROR(temp.Commit(path));
  stats.file_bytes = h.file_bytes;
  stats.seconds = progress.Seconds();
  return stats;
}

}  // namespace

Status InstallBrickSignalCleanup(const std::string& prefix) {
  if (g_slot.installed) return OkStatus();
  g_slot.prefix = prefix;  // before `installed`: a write that sees it sees the prefix
  struct sigaction sa {};
  sa.sa_handler = RemoveTemporaryAndReraise;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    // An ignored signal stays ignored (nohup, a background job of a script).
    struct sigaction old {};
    if (sigaction(sig, nullptr, &old) == 0 && old.sa_handler == SIG_IGN) continue;
    if (sigaction(sig, &sa, nullptr) != 0) {
      return Internal(std::string("sigaction: ") + std::strerror(errno));
    }
  }
  g_slot.installed = true;
  return OkStatus();
}

Result<BrickWriteStats> WriteBrickStore(SliceSource& source, const std::string& path,
                                        const BrickWriterOptions& options) {
  // An allocation that fails (a slice of a huge volume, under a memory
  // limit) becomes an error; the unwinding removed the temporary.
  try {
    return WriteStore(source, path, options);
  } catch (const std::bad_alloc&) {
    const SliceSource::Meta& m = source.meta();
    const double slice_mb =
        double(m.dims[0]) * double(m.dims[1]) * double(BrickVoxelBytes(m.type)) / 1e6;
    char buf[160];
    std::snprintf(buf, sizeof(buf),
                  ": out of memory (the writer holds about N+2 slices of %.1f MB each, "
                  "N = %d); not written",
                  slice_mb, options.brick_edge);
    return ResourceExhausted(path + buf);
  }
}

}  // namespace cvbar
