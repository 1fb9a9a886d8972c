#include "client/render/shm_sink.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>

namespace cvbar {
namespace {

constexpr char kMagic[4] = {'C', 'V', 'S', 'M'};
constexpr uint32_t kVersion = 1;
constexpr size_t kSlotHeader = 64;
constexpr size_t kViewportTable = 64;  // offset of the per-viewport table
constexpr size_t kLatest = 24;         // offset of the latest-slot word
constexpr uint64_t kMaxSlots = 16;     // what a reader accepts

size_t AlignUp(size_t x, size_t a) { return (x + a - 1) / a * a; }

void Put32(uint8_t* p, uint32_t v) { std::memcpy(p, &v, 4); }

uint32_t MagicWord() {
  uint32_t m;
  std::memcpy(&m, kMagic, 4);
  return m;
}

// Words shared with another process are accessed atomically: the latest word
// and each slot's sequence with acquire / release, the magic with release
// (stored last), and a reader loads every header field once, relaxed, into a
// local that it checks and then uses (never loading it again).
template <typename T>
T LoadShared(const uint8_t* p, std::memory_order order) {
  return std::atomic_ref<T>(*reinterpret_cast<T*>(const_cast<uint8_t*>(p))).load(order);
}
uint32_t Load32(const uint8_t* p) { return LoadShared<uint32_t>(p, std::memory_order_relaxed); }
uint64_t Load(const uint8_t* p) { return LoadShared<uint64_t>(p, std::memory_order_acquire); }
std::atomic_ref<uint64_t> Word(uint8_t* p) {
  return std::atomic_ref<uint64_t>(*reinterpret_cast<uint64_t*>(p));
}

std::string Errno() { return std::strerror(errno); }
std::string Octal(mode_t mode) {
  char text[8];
  std::snprintf(text, sizeof text, "%04o", unsigned(mode & 07777));
  return text;
}
std::string SizeText(double bytes) {
  char text[32];
  if (bytes >= 1073741824.0) {
    std::snprintf(text, sizeof text, "%.1f GiB", bytes / 1073741824.0);
  } else if (bytes >= 1048576.0) {
    std::snprintf(text, sizeof text, "%.1f MiB", bytes / 1048576.0);
  } else {
    std::snprintf(text, sizeof text, "%.0f KiB", bytes / 1024.0);
  }
  return text;
}
// The name users see in messages (Linux keeps POSIX shared memory there).
std::string Shown(const std::string& name) { return "/dev/shm/" + name; }

Status CheckName(const std::string& name) {
  bool ok = !name.empty() && name.size() <= 200;
  for (char c : name)
    ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-');
  if (!ok || name[0] == '.')
    return InvalidArgument("--out '" + name +
                           "': a shared-memory name is 1..200 characters of A-Z a-z 0-9 . _ -");
  return OkStatus();
}

// Removes the existing object /NAME when it is a stale frame buffer of ours
// (the rule in shm_sink.h); otherwise says why the name is not ours to take.
Status RemoveStale(const std::string& name) {
  const std::string path = "/" + name;
  const int fd = shm_open(path.c_str(), O_RDONLY, 0);
  if (fd < 0) {
    if (errno == ENOENT) return OkStatus();  // gone meanwhile
    return Status(errno == EACCES ? StatusCode::kPermissionDenied : StatusCode::kUnavailable,
                  "shm sink: " + Shown(name) + " exists: " + Errno() + " (choose another --out)");
  }
  struct Closer {
    int fd;
    ~Closer() { close(fd); }
  } closer{fd};
  const std::string exists = "shm sink: " + Shown(name) + " exists";
  struct stat st;
  if (fstat(fd, &st) != 0) return Unavailable(exists + ": " + Errno());
  if (st.st_uid != geteuid())
    return Status(StatusCode::kPermissionDenied, exists + " and belongs to uid " +
                                                     std::to_string(st.st_uid) +
                                                     ": not reused (choose another --out)");
  if (!S_ISREG(st.st_mode) || (st.st_mode & 077) != 0)
    return Status(StatusCode::kPermissionDenied,
                  exists + " with mode " + Octal(st.st_mode) +
                      " (others may read or write it): not reused; remove it or choose "
                      "another --out");
  if (flock(fd, LOCK_EX | LOCK_NB) != 0)
    return Status(StatusCode::kAlreadyExists,
                  exists + " and another renderer is writing it (choose another --out)");
  char magic[4] = {};
  if (pread(fd, magic, 4, 0) != 4 || std::memcmp(magic, kMagic, 4) != 0)
    return Status(StatusCode::kAlreadyExists,
                  exists +
                      " and is not a cvbar-render frame buffer: not removed (choose "
                      "another --out)");
  // A frame buffer of ours whose renderer died: ours to replace.
  if (shm_unlink(path.c_str()) != 0 && errno != ENOENT)
    return Unavailable(exists + ": cannot remove the stale object: " + Errno());
  return OkStatus();
}

// The layout a reader found, every field loaded once and checked.
struct Layout {
  uint64_t header = 0, slots = 0, slot_bytes = 0;
  int viewports = 0;
  struct View {
    uint64_t width = 0, height = 0, stride = 0, offset = 0;
  };
  std::array<View, ShmSink::kMaxViewports> views;
};

// Loads the header of the `bytes` mapped at `b` (at least kViewportTable)
// into *out; kDataLoss naming the first field that does not fit.
Status LoadLayout(const uint8_t* b, size_t bytes, Layout* out) {
  Layout& l = *out;
  if (Load32(b) != MagicWord() || Load32(b + 4) != kVersion)
    return DataLoss("not a cvbar-render frame buffer (magic/version)");
  l.header = Load32(b + 8);
  l.slots = Load32(b + 12);
  const uint64_t n = Load32(b + 16);
  l.slot_bytes = Load32(b + 20);
  const std::string fit = " bytes does not fit the object's " + std::to_string(bytes) + " bytes";
  if (n < 1 || n > ShmSink::kMaxViewports)
    return DataLoss("viewport count " + std::to_string(n) + " is not in [1, 16]");
  if (l.slots < 1 || l.slots > kMaxSlots)
    return DataLoss("slot count " + std::to_string(l.slots) + " is not in [1, 16]");
  if (l.header < kViewportTable + 16 * n || l.header % 8 != 0 || l.header > bytes)
    return DataLoss("header of " + std::to_string(l.header) + fit);
  if (l.slot_bytes < kSlotHeader || l.slot_bytes % 8 != 0 ||
      l.header + l.slots * l.slot_bytes > bytes)
    return DataLoss(std::to_string(l.slots) + " slots of " + std::to_string(l.slot_bytes) +
                    " bytes after a header of " + std::to_string(l.header) + fit);
  l.viewports = static_cast<int>(n);
  uint64_t pixels = 0;
  for (int v = 0; v < l.viewports; ++v) {
    const uint8_t* e = b + kViewportTable + 16 * v;
    Layout::View& view = l.views[v];
    view = {Load32(e), Load32(e + 4), Load32(e + 8), Load32(e + 12)};
    // Every product below is under 2^50: no overflow.
    if (view.width < 1 || view.height < 1 || view.width > ShmSink::kMaxSide ||
        view.height > ShmSink::kMaxSide || view.stride < 4 * view.width ||
        view.stride > l.slot_bytes || view.offset < kSlotHeader || view.offset > l.slot_bytes ||
        (view.height - 1) * view.stride + 4 * view.width > l.slot_bytes - view.offset)
      return DataLoss("viewport " + std::to_string(v) + " (" + std::to_string(view.width) + "x" +
                      std::to_string(view.height) + ", stride " + std::to_string(view.stride) +
                      " at offset " + std::to_string(view.offset) + ") does not fit its slot of " +
                      std::to_string(l.slot_bytes) + " bytes");
    pixels += 4 * view.width * view.height;
  }
  if (pixels > l.slot_bytes - kSlotHeader)
    return DataLoss("the viewports' " + std::to_string(pixels) + " bytes of pixels exceed a slot");
  return OkStatus();
}

Status Prefixed(const std::string& prefix, const Status& s) {
  return Status(s.code(), prefix + ": " + s.message());
}

}  // namespace

Result<std::unique_ptr<ShmSink>> ShmSink::Create(const std::string& name) {
  CVBAR_RETURN_IF_ERROR(CheckName(name));
  const std::string path = "/" + name;
  for (int attempt = 0;; ++attempt) {
    const int fd = shm_open(path.c_str(), O_RDWR | O_CREAT | O_EXCL, 0600);
    if (fd >= 0) {
      // Ours alone. 0600 exactly, whatever the umask; locked while we write.
      if (fchmod(fd, 0600) != 0 || flock(fd, LOCK_EX | LOCK_NB) != 0) {
        const std::string error = Errno();
        shm_unlink(path.c_str());
        close(fd);
        return Unavailable("shm sink: " + Shown(name) + ": " + error);
      }
      return std::unique_ptr<ShmSink>(new ShmSink(name, fd));
    }
    if (errno != EEXIST) return Unavailable("shm sink: " + Shown(name) + ": " + Errno());
    if (attempt == 1)
      return Status(StatusCode::kAlreadyExists,
                    "shm sink: " + Shown(name) + " was created again by someone else meanwhile");
    CVBAR_RETURN_IF_ERROR(RemoveStale(name));
  }
}

ShmSink::~ShmSink() {
  if (base_ != nullptr) munmap(base_, bytes_);
  if (fd_ < 0) return;
  // Unlinks the name only while it is still this object (it could have been
  // removed by hand and taken by another renderer since).
  const std::string path = "/" + name_;
  const int named = shm_open(path.c_str(), O_RDONLY, 0);
  if (named >= 0) {
    struct stat a, b;
    if (fstat(fd_, &a) == 0 && fstat(named, &b) == 0 && a.st_dev == b.st_dev &&
        a.st_ino == b.st_ino)
      shm_unlink(path.c_str());
    close(named);
  }
  close(fd_);
}

Status ShmSink::Map(const std::vector<std::array<int, 2>>& sizes) {
  const int n = static_cast<int>(sizes.size());
  if (n < 1 || n > kMaxViewports)
    return InvalidArgument("shm sink: " + std::to_string(n) + " viewports (at most 16)");
  std::vector<size_t> offsets(n);
  size_t offset = kSlotHeader;
  for (int v = 0; v < n; ++v) {
    const auto [w, h] = sizes[v];
    if (w < 1 || h < 1 || w > kMaxSide || h > kMaxSide)
      return InvalidArgument("shm sink: viewport " + std::to_string(v) + " is " +
                             std::to_string(w) + "x" + std::to_string(h) +
                             " (each side 1..65536 pixels)");
    offsets[v] = offset;
    offset = AlignUp(offset + size_t(4) * w * h, 64);
  }
  const size_t slot_bytes = offset;
  if (slot_bytes > UINT32_MAX)
    return InvalidArgument("shm sink: the viewports need " + SizeText(double(slot_bytes)) +
                           " a frame (at most 4 GiB)");
  const size_t header = AlignUp(kViewportTable + 16 * size_t(n), 4096);
  const size_t bytes = header + kSlots * slot_bytes;
  // Reserved now: tmpfs pages that ftruncate alone leaves unallocated would
  // be a SIGBUS at the first write that finds /dev/shm full.
  int error;
  do {
    error = posix_fallocate(fd_, 0, static_cast<off_t>(bytes));
  } while (error == EINTR);  // tmpfs gives up on a pending signal; SA_RESTART does not retry it
  if (error != 0) {
    std::string room;
    struct statvfs fs;
    if (fstatvfs(fd_, &fs) == 0)
      room = ", " + SizeText(double(fs.f_bavail) * fs.f_frsize) + " free";
    return ResourceExhausted("shm sink: " + Shown(name_) + ": cannot reserve " +
                             SizeText(double(bytes)) + " for " + std::to_string(kSlots) +
                             " frames: " + std::strerror(error) + room);
  }
  void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0);
  if (p == MAP_FAILED) return Unavailable("shm sink: " + Shown(name_) + ": mmap: " + Errno());
  base_ = static_cast<uint8_t*>(p);
  bytes_ = bytes;
  header_bytes_ = header;
  slot_bytes_ = slot_bytes;
  sizes_ = sizes;
  offsets_ = std::move(offsets);
  Put32(base_ + 4, kVersion);
  Put32(base_ + 8, static_cast<uint32_t>(header));
  Put32(base_ + 12, kSlots);
  Put32(base_ + 16, static_cast<uint32_t>(n));
  Put32(base_ + 20, static_cast<uint32_t>(slot_bytes));
  for (int v = 0; v < n; ++v) {
    uint8_t* e = base_ + kViewportTable + 16 * v;
    Put32(e, static_cast<uint32_t>(sizes[v][0]));
    Put32(e + 4, static_cast<uint32_t>(sizes[v][1]));
    Put32(e + 8, static_cast<uint32_t>(4 * sizes[v][0]));
    Put32(e + 12, static_cast<uint32_t>(offsets_[v]));
  }
  // Last: a reader that sees the magic sees the whole header.
  std::atomic_ref<uint32_t>(*reinterpret_cast<uint32_t*>(base_))
      .store(MagicWord(), std::memory_order_release);
  return OkStatus();
}

uint8_t* ShmSink::CurrentSlot() const {
  return base_ + header_bytes_ + size_t(slot_) * slot_bytes_;
}

void ShmSink::Write(int viewport, const RgbaImageView& image) {
  uint8_t* slot = CurrentSlot();
  if (!writing_) {
    // Odd: a reader that catches this slot now retries.
    Word(slot).store(++sequence_ | 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    writing_ = true;
  }
  uint8_t* dst = slot + offsets_[viewport];
  const size_t row = size_t(4) * image.width;
  for (int y = 0; y < image.height; ++y) std::memcpy(dst + y * row, image.row(y), row);
}

Status ShmSink::Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) {
  if (base_ == nullptr) {
    // First frame: stage it; the object is sized at its end.
    if (staged_.size() < frame.viewports.size()) {
      staged_.resize(frame.viewports.size());
      staged_sizes_.resize(frame.viewports.size(), {0, 0});
    }
    if (viewport < 0 || viewport >= static_cast<int>(staged_.size()))
      return InvalidArgument("shm sink: viewport " + std::to_string(viewport) + " out of range");
    std::vector<uint8_t>& dst = staged_[viewport];
    const size_t row = size_t(4) * image.width;
    dst.resize(row * image.height);
    for (int y = 0; y < image.height; ++y) std::memcpy(&dst[y * row], image.row(y), row);
    staged_sizes_[viewport] = {image.width, image.height};
    return OkStatus();
  }
  const int n = static_cast<int>(sizes_.size());
  if (static_cast<int>(frame.viewports.size()) != n || viewport < 0 || viewport >= n)
    return InvalidArgument("shm sink: the frame has " + std::to_string(frame.viewports.size()) +
                           " viewports, the first had " + std::to_string(n));
  if (sizes_[viewport] != std::array<int, 2>{image.width, image.height})
    return InvalidArgument("shm sink: viewport " + std::to_string(viewport) + " changed size to " +
                           std::to_string(image.width) + "x" + std::to_string(image.height));
  Write(viewport, image);
  return OkStatus();
}

Status ShmSink::EndFrame(const StereoFrame& frame) {
  if (base_ == nullptr) {
    if (staged_.empty()) return OkStatus();
    CVBAR_RETURN_IF_ERROR(Map(staged_sizes_));
    for (int v = 0; v < static_cast<int>(sizes_.size()); ++v) {
      const auto [w, h] = staged_sizes_[v];
      Write(v, RgbaImageView{w, h, size_t(4) * w, staged_[v].data()});
    }
    staged_.clear();
    staged_.shrink_to_fit();
  }
  if (!writing_) return OkStatus();
  uint8_t* slot = CurrentSlot();
  std::memcpy(slot + 8, &frame.index, 8);
  sequence_ = (sequence_ | 1) + 1;  // even: whole
  Word(slot).store(sequence_, std::memory_order_release);
  Word(base_ + kLatest).store(uint64_t(slot_) + 1, std::memory_order_release);
  slot_ = (slot_ + 1) % kSlots;
  writing_ = false;
  return OkStatus();
}

Result<std::unique_ptr<ShmFrameReader>> ShmFrameReader::Open(const std::string& name) {
  CVBAR_RETURN_IF_ERROR(CheckName(name));
  const std::string path = Shown(name);
  std::unique_ptr<ShmFrameReader> r(new ShmFrameReader());
  r->path_ = path;
  r->fd_ = shm_open(("/" + name).c_str(), O_RDONLY, 0);
  if (r->fd_ < 0) return NotFound(path + ": " + Errno());
  struct stat st;
  if (fstat(r->fd_, &st) != 0) return Unavailable(path + ": " + Errno());
  if ((st.st_mode & 077) != 0)
    return Status(StatusCode::kPermissionDenied,
                  path + " has mode " + Octal(st.st_mode) +
                      ": not a cvbar-render frame buffer (those are 0600), not read");
  if (st.st_size == 0) return Unavailable(path + ": not set up yet (no frame)");
  if (st.st_size < off_t(kViewportTable)) return DataLoss(path + ": too small for a frame header");
  const size_t bytes = static_cast<size_t>(st.st_size);
  void* p = mmap(nullptr, bytes, PROT_READ, MAP_SHARED, r->fd_, 0);
  if (p == MAP_FAILED) return Unavailable(path + ": mmap: " + Errno());
  r->base_ = static_cast<const uint8_t*>(p);
  r->bytes_ = bytes;
  if (LoadShared<uint32_t>(r->base_, std::memory_order_acquire) == 0)
    return Unavailable(path + ": not set up yet (no magic)");
  Layout layout;
  if (Status s = LoadLayout(r->base_, bytes, &layout); !s.ok()) return Prefixed(path, s);
  return r;
}

ShmFrameReader::~ShmFrameReader() {
  if (base_ != nullptr) munmap(const_cast<uint8_t*>(base_), bytes_);
  if (fd_ >= 0) close(fd_);
}

Result<ShmFrame> ShmFrameReader::ReadLatest() const {
  // Everything is checked again: the writer may have changed it since Open().
  struct stat st;
  if (fstat(fd_, &st) != 0 || st.st_size < off_t(bytes_))
    return DataLoss(path_ + ": the object shrank below the " + std::to_string(bytes_) +
                    " bytes mapped");
  Layout l;
  if (Status s = LoadLayout(base_, bytes_, &l); !s.ok()) return Prefixed(path_, s);
  for (int attempt = 0; attempt < 8; ++attempt) {
    const uint64_t latest = Load(base_ + kLatest);
    if (latest == 0) return Unavailable("no frame yet");
    if (latest > l.slots)
      return DataLoss(path_ + ": latest slot " + std::to_string(latest - 1) + " out of range");
    const uint8_t* slot = base_ + l.header + (latest - 1) * l.slot_bytes;
    const uint64_t before = Load(slot);
    if (before & 1) continue;
    ShmFrame f;
    std::memcpy(&f.frame_index, slot + 8, 8);
    f.viewports.resize(l.viewports);
    for (int v = 0; v < l.viewports; ++v) {
      const Layout::View& e = l.views[v];
      ShmFrame::View& view = f.viewports[v];
      view.width = static_cast<int>(e.width);
      view.height = static_cast<int>(e.height);
      const size_t row = size_t(4) * e.width;
      view.rgba.resize(row * e.height);
      for (size_t y = 0; y < e.height; ++y)
        std::memcpy(&view.rgba[y * row], slot + e.offset + y * e.stride, row);
    }
    std::atomic_thread_fence(std::memory_order_acquire);
    if (Load(slot) == before) return f;
  }
  return Unavailable("the renderer overwrote the newest frame during every attempt");
}

}  // namespace cvbar
