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
#include <deque>
#include <new>
#include <random>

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

// ---- Sources.

namespace {

class VolumeSource final : public SliceSource {
 public:
  explicit VolumeSource(Volume v) : v_(std::move(v)) {
    meta_.dims = v_.dims;
    meta_.type = v_.voxels16.empty() ? BrickVoxelType::kU8 : BrickVoxelType::kU16;
    meta_.spacing_m = v_.spacing_m;
    meta_.ras_from_index = v_.ras_from_index;
    meta_.anatomical = v_.anatomical;
    meta_.window_low = v_.window_low;
    meta_.window_high = v_.window_high;
    meta_.name = v_.source;
  }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    const size_t n = size_t(meta_.dims[0]) * size_t(meta_.dims[1]);
    if (meta_.type == BrickVoxelType::kU16) {
      std::memcpy(out, v_.voxels16.data() + n * size_t(z), n * 2);
    } else {
      std::memcpy(out, v_.voxels.data() + n * size_t(z), n);
    }
    return OkStatus();
  }

 private:
  Volume v_;
  Meta meta_;
};

class RawSource final : public SliceSource {
 public:
  RawSource(int fd, RawVolumeSpec spec, Meta meta)
      : fd_(fd), spec_(std::move(spec)), meta_(std::move(meta)) {}
  ~RawSource() override { close(fd_); }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    const size_t bytes =
        size_t(meta_.dims[0]) * size_t(meta_.dims[1]) * size_t(BrickVoxelBytes(meta_.type));
    off_t at = off_t(spec_.header_bytes) + off_t(bytes) * z;
    size_t done = 0;
    while (done < bytes) {
      const ssize_t n = pread(fd_, out + done, bytes - done, at + off_t(done));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        return DataLoss(spec_.path + ": slice " + std::to_string(z) + ": " +
                        (n < 0 ? std::strerror(errno) : "unexpected end of file"));
      }
      done += size_t(n);
    }
    if (meta_.type == BrickVoxelType::kU16 && spec_.big_endian) {
      auto* p = reinterpret_cast<uint16_t*>(out);
      for (size_t i = 0; i < bytes / 2; ++i) p[i] = uint16_t((p[i] >> 8) | (p[i] << 8));
    }
    return OkStatus();
  }

 private:
  int fd_;
  RawVolumeSpec spec_;
  Meta meta_;
};

class ProceduralSource final : public SliceSource {
 public:
  explicit ProceduralSource(int size) : size_(size) {
    meta_.dims = {size, size, size};
    meta_.name = "procedural " + std::to_string(size);
  }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    for (int y = 0; y < size_; ++y) {
      for (int x = 0; x < size_; ++x) *out++ = ProceduralVoxel(x, y, z, size_);
    }
    return OkStatus();
  }

 private:
  int size_;
  Meta meta_;
};

}  // namespace

std::unique_ptr<SliceSource> MakeVolumeSource(Volume volume) {
  return std::make_unique<VolumeSource>(std::move(volume));
}

Result<std::unique_ptr<SliceSource>> MakeRawSource(const RawVolumeSpec& spec) {
  CVBAR_RETURN_IF_ERROR(spec.Check());
  if (spec.type != VoxelType::kU8 && spec.type != VoxelType::kU16) {
    return InvalidArgument(spec.path + ": type: " + VoxelTypeName(spec.type) +
                           " is not streamed (u8, u16; other types through the volume loader)");
  }
  SliceSource::Meta meta;
  meta.dims = spec.dims;
  meta.type = spec.type == VoxelType::kU16 ? BrickVoxelType::kU16 : BrickVoxelType::kU8;
  meta.spacing_m = spec.spacing_m;
  meta.window_high = spec.type == VoxelType::kU16 ? 65535 : 255;
  meta.name = spec.path;
  const int fd = open(spec.path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return NotFound(spec.path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  const uint64_t need = uint64_t(spec.header_bytes) +
                        uint64_t(spec.dims[0]) * uint64_t(spec.dims[1]) * uint64_t(spec.dims[2]) *
                            uint64_t(BrickVoxelBytes(meta.type));
  if (fstat(fd, &st) != 0 || uint64_t(st.st_size) < need) {
    const uint64_t have = uint64_t(st.st_size);
    close(fd);
    return DataLoss(spec.path + ": truncated: the spec needs " + std::to_string(need) +
                    " bytes, the file has " + std::to_string(have));
  }
  return std::unique_ptr<SliceSource>(new RawSource(fd, spec, std::move(meta)));
}

std::unique_ptr<SliceSource> MakeProceduralSource(int size) {
  return std::make_unique<ProceduralSource>(size);
}

uint8_t ProceduralVoxel(int x, int y, int z, int size) {
  // Coordinates in half voxels from the centre, so r2 is exact in integers.
  const int64_t dx = 2 * int64_t(x) + 1 - size, dy = 2 * int64_t(y) + 1 - size,
                dz = 2 * int64_t(z) + 1 - size;
  const int64_t r2 = dx * dx + dy * dy + dz * dz, big_r2 = int64_t(size) * size;
  if (r2 >= big_r2) return 0;
  if (r2 * 4 < big_r2) return 255;  // the core: r < size / 4 voxels
  uint32_t h = uint32_t(x) * 0x9E3779B1u ^ uint32_t(y) * 0x85EBCA77u ^ uint32_t(z) * 0xC2B2AE3Du;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  const int band = int(r2 * 12 / big_r2);
  return uint8_t((band % 2 ? 200 : 60) + (h & 31));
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

uint64_t AlignUp(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

Status PWriteAll(int fd, const void* data, size_t bytes, uint64_t at, const std::string& path) {
  const auto* p = static_cast<const uint8_t*>(data);
  while (bytes > 0) {
    const ssize_t n = pwrite(fd, p, bytes, off_t(at));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return DataLoss(path + ": write: " + std::strerror(errno));
    p += n;
    at += uint64_t(n);
    bytes -= size_t(n);
  }
  return OkStatus();
}

// The writer's own buffers, counted so the peak can be reported and tested.
struct Accounting {
  size_t now = 0, peak = 0;
  void Add(size_t b) { peak = std::max(peak, now += b); }
  void Sub(size_t b) { now -= b; }
};

// The output file and what every level shares.
struct Output {
  std::string path;  // the temporary being written
  std::string name;  // the output path, for messages
  int fd = -1;
  uint64_t index_offset = 0, payload_end = 0;
  std::vector<LevelEntry> levels;
  BrickWriterOptions options;
  BrickVoxelType type = BrickVoxelType::kU8;
  BrickWriteStats* stats = nullptr;
  Accounting* acct = nullptr;
  std::vector<uint8_t> compressed;  // scratch, reused
};

// One pyramid level: receives its slices in z order, cuts each finished row
// of bricks, and averages pairs of slices into the next level's slices.
template <typename T>
class LevelBuilder {
 public:
  LevelBuilder(int level, Output* out, LevelBuilder* next)
      : level_(level), out_(out), next_(next), le_(out->levels[size_t(level)]) {
    n_ = out->options.brick_edge;
    e_ = n_ + 2;
    brick_.resize(size_t(e_) * e_ * e_);
    out_->acct->Add(brick_.size() * sizeof(T));
  }
  ~LevelBuilder() {
    for (const auto& s : slices_) out_->acct->Sub(s.size() * sizeof(T));
    out_->acct->Sub(brick_.size() * sizeof(T));
  }

  Status Push(std::vector<T> slice) {
    const int z = next_z_++;
    out_->acct->Add(slice.size() * sizeof(T));
    slices_.push_back(std::move(slice));
    if (next_ != nullptr) {
      // Level k+1 slice z/2 averages slices z-1 and z; an odd last slice pairs with itself.
      if (z % 2 == 1) {
        CVBAR_RETURN_IF_ERROR(next_->Push(Downsample(Slice(z - 1), Slice(z))));
      } else if (z == le_.dims[2] - 1) {
        CVBAR_RETURN_IF_ERROR(next_->Push(Downsample(Slice(z), Slice(z))));
      }
    }
    while (row_ < le_.grid[2] && std::min(row_ * n_ + n_, le_.dims[2] - 1) <= z) {
      CVBAR_RETURN_IF_ERROR(EmitRow(row_++));
      // The next row needs slices from row_ * N - 1 on.
      while (first_z_ < row_ * n_ - 1 && slices_.size() > 1) {
        out_->acct->Sub(slices_.front().size() * sizeof(T));
        slices_.pop_front();
        ++first_z_;
      }
    }
    return OkStatus();
  }

 private:
  const std::vector<T>& Slice(int z) const { return slices_[size_t(z - first_z_)]; }

  std::vector<T> Downsample(const std::vector<T>& a, const std::vector<T>& b) const {
    const int dx = le_.dims[0], dy = le_.dims[1];
    const int hx = (dx + 1) / 2, hy = (dy + 1) / 2;
    std::vector<T> o(size_t(hx) * size_t(hy));
    for (int j = 0; j < hy; ++j) {
      const size_t y0 = size_t(2 * j) * dx, y1 = size_t(std::min(2 * j + 1, dy - 1)) * dx;
      for (int i = 0; i < hx; ++i) {
        const size_t x0 = size_t(2 * i), x1 = size_t(std::min(2 * i + 1, dx - 1));
        const uint32_t sum = uint32_t(a[y0 + x0]) + a[y0 + x1] + a[y1 + x0] + a[y1 + x1] +
                             b[y0 + x0] + b[y0 + x1] + b[y1 + x0] + b[y1 + x1];
        o[size_t(j) * hx + i] = T((sum + 4) / 8);
      }
    }
    return o;
  }

  Status EmitRow(int bz) {
    for (int by = 0; by < le_.grid[1]; ++by) {
      for (int bx = 0; bx < le_.grid[0]; ++bx) CVBAR_RETURN_IF_ERROR(EmitBrick(bx, by, bz));
    }
    return OkStatus();
  }

  Status EmitBrick(int bx, int by, int bz) {
    const int dx = le_.dims[0], dy = le_.dims[1], dz = le_.dims[2];
    const int x0 = bx * n_ - 1, y0 = by * n_ - 1, z0 = bz * n_ - 1;
    constexpr uint32_t kFull = sizeof(T) == 2 ? 65535 : 255;
    constexpr int kBinShift = sizeof(T) == 2 ? 12 : 4;
    BrickEntry entry{};
    entry.x = uint32_t(bx);
    entry.y = uint32_t(by);
    entry.z = uint32_t(bz);
    entry.level = uint8_t(level_);
    entry.raw_bytes = uint32_t(brick_.size() * sizeof(T));
    uint32_t lo = kFull, hi = 0;
    uint64_t sum = 0, own = 0;
    T* dst = brick_.data();
    for (int w = 0; w < e_; ++w) {
      const int z = std::clamp(z0 + w, 0, dz - 1);
      const std::vector<T>& s = Slice(z);
      const bool own_z = w >= 1 && w <= n_ && z0 + w < dz;
      for (int v = 0; v < e_; ++v) {
        const int y = std::clamp(y0 + v, 0, dy - 1);
        const T* row = s.data() + size_t(y) * dx;
        const bool own_zy = own_z && v >= 1 && v <= n_ && y0 + v < dy;
        for (int u = 0; u < e_; ++u) {
          const T val = row[std::clamp(x0 + u, 0, dx - 1)];
          *dst++ = val;
          lo = std::min<uint32_t>(lo, val);
          hi = std::max<uint32_t>(hi, val);
          if (own_zy && u >= 1 && u <= n_ && x0 + u < dx) {
            sum += val;
            ++own;
            ++entry.histogram[val >> kBinShift];
          }
        }
      }
    }
    entry.min = uint16_t(lo);
    entry.max = uint16_t(hi);
    const double mean = own ? double(sum) / double(own) : 0.0;
    entry.mean = float(mean);
    BrickWriteStats& st = *out_->stats;
    ++st.bricks_per_level[size_t(level_)];
    if (hi == 0) entry.flags |= kBrickEmpty;
    if (mean < out_->options.black * kFull) {
      entry.flags |= kBrickBlack;
      ++st.black;
      if (hi == 0) ++st.empty;
    } else if (mean > out_->options.white * kFull) {
      entry.flags |= kBrickWhite;
      ++st.white;
    }
    if (!(entry.flags & (kBrickBlack | kBrickWhite))) {
      entry.codec = uint8_t(out_->options.codec);
      const size_t cap = out_->compressed.capacity();
      CVBAR_RETURN_IF_ERROR(EncodeBrick(
          out_->options.codec, reinterpret_cast<const uint8_t*>(brick_.data()), entry.raw_bytes, e_,
          out_->type, out_->options.zstd_level, &out_->compressed));
      out_->acct->Add(out_->compressed.capacity() - std::min(cap, out_->compressed.capacity()));
      entry.compressed_bytes = uint32_t(out_->compressed.size());
      entry.checksum = BrickCrc32(out_->compressed.data(), out_->compressed.size());
      entry.offset = out_->payload_end;
      CVBAR_RETURN_IF_ERROR(PWriteAll(out_->fd, out_->compressed.data(), out_->compressed.size(),
                                      entry.offset, out_->name));
      out_->payload_end = AlignUp(entry.offset + entry.compressed_bytes, kBrickPayloadAlignment);
      st.raw_bytes += entry.raw_bytes;
      st.payload_bytes += entry.compressed_bytes;
    }
    const uint64_t i =
        le_.first_brick + uint64_t(bx) +
        uint64_t(le_.grid[0]) * (uint64_t(by) + uint64_t(le_.grid[1]) * uint64_t(bz));
    return PWriteAll(out_->fd, &entry, sizeof(entry), out_->index_offset + i * sizeof(BrickEntry),
                     out_->name);
  }

  int level_;
  Output* out_;
  LevelBuilder* next_;
  const LevelEntry& le_;
  int n_ = 0, e_ = 0;
  std::deque<std::vector<T>> slices_;  // slices first_z_ .. next_z_ - 1
  int first_z_ = 0, next_z_ = 0, row_ = 0;
  std::vector<T> brick_;  // (N+2)^3 scratch
};

// "\rcvbar-brick:  42% 180.3 MB/s, 12 s left" at most 5 times a second.
class Progress {
 public:
  Progress(bool on, uint64_t total) : on_(on), total_(total), start_(Clock::now()) {}
  void Update(uint64_t done, bool last = false) {
    if (!on_) return;
    const auto now = Clock::now();
    if (!last && now - shown_ < std::chrono::milliseconds(200)) return;
    shown_ = now;
    const double s = std::chrono::duration<double>(now - start_).count();
    const double rate = s > 0 ? done / s : 0;
    const double left = rate > 0 ? (total_ - done) / rate : 0;
    std::fprintf(stderr, "\rcvbar-brick: %3d%% %7.1f MB/s, %.0f s left   ",
                 int(total_ ? 100 * done / total_ : 100), rate / 1e6, left);
    if (last) std::fprintf(stderr, "\n");
  }
  double Seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  using Clock = std::chrono::steady_clock;
  bool on_;
  uint64_t total_;
  Clock::time_point start_, shown_{};
};

template <typename T>
Status WriteLevels(SliceSource& source, Output& out, Progress& progress) {
  // The builders, coarsest last; level k pushes into level k+1.
  std::deque<LevelBuilder<T>> builders;
  std::vector<LevelBuilder<T>*> ptrs(out.levels.size());
  for (int l = int(out.levels.size()) - 1; l >= 0; --l) {
    builders.emplace_front(l, &out, l + 1 < int(out.levels.size()) ? ptrs[size_t(l) + 1] : nullptr);
    ptrs[size_t(l)] = &builders.front();
  }
  const SliceSource::Meta& m = source.meta();
  const size_t n = size_t(m.dims[0]) * size_t(m.dims[1]);
  for (int z = 0; z < m.dims[2]; ++z) {
    std::vector<T> slice(n);
    CVBAR_RETURN_IF_ERROR(source.ReadSlice(z, reinterpret_cast<uint8_t*>(slice.data())));
    out.stats->input_bytes += n * sizeof(T);
    CVBAR_RETURN_IF_ERROR(ptrs[0]->Push(std::move(slice)));
    progress.Update(out.stats->input_bytes);
  }
  return OkStatus();
}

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
