#include "client/render/shm_sink.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cstring>

namespace cvbar {
namespace {

constexpr char kMagic[4] = {'C', 'V', 'S', 'M'};
constexpr uint32_t kVersion = 1;
constexpr size_t kSlotHeader = 64;
constexpr size_t kViewportTable = 64;  // offset of the per-viewport table
constexpr size_t kLatest = 24;         // offset of the latest-slot word

size_t AlignUp(size_t x, size_t a) { return (x + a - 1) / a * a; }

uint32_t Get32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
void Put32(uint8_t* p, uint32_t v) { std::memcpy(p, &v, 4); }

// The header's latest word and each slot's sequence are shared with another
// process: 8-byte aligned words accessed atomically (acquire / release).
std::atomic_ref<uint64_t> Word(uint8_t* p) {
  return std::atomic_ref<uint64_t>(*reinterpret_cast<uint64_t*>(p));
}
uint64_t Load(const uint8_t* p) {
  return std::atomic_ref<uint64_t>(*reinterpret_cast<uint64_t*>(const_cast<uint8_t*>(p)))
      .load(std::memory_order_acquire);
}

Status CheckName(const std::string& name) {
  bool ok = !name.empty() && name.size() <= 200;
  for (char c : name)
    ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-');
  if (!ok || name[0] == '.')
    return InvalidArgument("--out '" + name +
                           "': a shared-memory name is 1..200 characters of A-Z a-z 0-9 . _ -");
  return OkStatus();
}

}  // namespace

Result<std::unique_ptr<ShmSink>> ShmSink::Create(const std::string& name) {
  CVBAR_RETURN_IF_ERROR(CheckName(name));
  return std::unique_ptr<ShmSink>(new ShmSink(name));
}

ShmSink::~ShmSink() {
  if (base_ != nullptr) {
    munmap(base_, bytes_);
    shm_unlink(("/" + name_).c_str());
  }
}

Status ShmSink::Map(const std::vector<std::array<int, 2>>& sizes) {
  const int n = static_cast<int>(sizes.size());
  if (n < 1 || n > kMaxViewports)
    return InvalidArgument("shm sink: " + std::to_string(n) + " viewports (at most 16)");
  std::vector<std::array<uint32_t, 4>> table(n);
  size_t offset = kSlotHeader;
  for (int v = 0; v < n; ++v) {
    const uint32_t w = static_cast<uint32_t>(sizes[v][0]), h = static_cast<uint32_t>(sizes[v][1]);
    table[v] = {w, h, 4 * w, static_cast<uint32_t>(offset)};
    offset = AlignUp(offset + size_t(4) * w * h, 64);
  }
  const size_t slot_bytes = offset;
  const size_t header = AlignUp(kViewportTable + 16 * size_t(n), 4096);
  const size_t bytes = header + kSlots * slot_bytes;
  if (slot_bytes > UINT32_MAX) return InvalidArgument("shm sink: viewports too large");
  const std::string path = "/" + name_;
  const int fd = shm_open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC, 0600);
  if (fd < 0) return Unavailable("shm sink: " + path + ": " + std::strerror(errno));
  if (ftruncate(fd, static_cast<off_t>(bytes)) != 0) {
    const std::string error = std::strerror(errno);
    close(fd);
    shm_unlink(path.c_str());
    return ResourceExhausted("shm sink: " + path + ": cannot size to " + std::to_string(bytes) +
                             " bytes: " + error);
  }
  void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  close(fd);
  if (p == MAP_FAILED) {
    shm_unlink(path.c_str());
    return Unavailable("shm sink: " + path + ": mmap: " + std::strerror(errno));
  }
  base_ = static_cast<uint8_t*>(p);
  bytes_ = bytes;
  std::memcpy(base_, kMagic, 4);
  Put32(base_ + 4, kVersion);
  Put32(base_ + 8, static_cast<uint32_t>(header));
  Put32(base_ + 12, kSlots);
  Put32(base_ + 16, static_cast<uint32_t>(n));
  Put32(base_ + 20, static_cast<uint32_t>(slot_bytes));
  for (int v = 0; v < n; ++v)
    for (int k = 0; k < 4; ++k) Put32(base_ + kViewportTable + 16 * v + 4 * k, table[v][k]);
  viewports_ = n;
  return OkStatus();
}

uint8_t* ShmSink::CurrentSlot() const {
  return base_ + Get32(base_ + 8) + size_t(slot_) * Get32(base_ + 20);
}

void ShmSink::Write(int viewport, const RgbaImageView& image) {
  uint8_t* slot = CurrentSlot();
  if (!writing_) {
    // Odd: a reader that catches this slot now retries.
    Word(slot).store(++sequence_ | 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    writing_ = true;
  }
  uint8_t* dst = slot + Get32(base_ + kViewportTable + 16 * viewport + 12);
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
  if (static_cast<int>(frame.viewports.size()) != viewports_ || viewport < 0 ||
      viewport >= viewports_)
    return InvalidArgument("shm sink: the frame has " + std::to_string(frame.viewports.size()) +
                           " viewports, the first had " + std::to_string(viewports_));
  const uint8_t* entry = base_ + kViewportTable + 16 * viewport;
  if (Get32(entry) != uint32_t(image.width) || Get32(entry + 4) != uint32_t(image.height))
    return InvalidArgument("shm sink: viewport " + std::to_string(viewport) + " changed size to " +
                           std::to_string(image.width) + "x" + std::to_string(image.height));
  Write(viewport, image);
  return OkStatus();
}

Status ShmSink::EndFrame(const StereoFrame& frame) {
  if (base_ == nullptr) {
    if (staged_.empty()) return OkStatus();
    CVBAR_RETURN_IF_ERROR(Map(staged_sizes_));
    for (int v = 0; v < viewports_; ++v) {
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
  const std::string path = "/" + name;
  const int fd = shm_open(path.c_str(), O_RDONLY, 0);
  if (fd < 0) return NotFound(path + ": " + std::strerror(errno));
  struct stat st;
  if (fstat(fd, &st) != 0 || st.st_size < off_t(kViewportTable)) {
    close(fd);
    return DataLoss(path + ": too small for a frame header");
  }
  const size_t bytes = static_cast<size_t>(st.st_size);
  void* p = mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
  close(fd);
  if (p == MAP_FAILED) return Unavailable(path + ": mmap: " + std::strerror(errno));
  std::unique_ptr<ShmFrameReader> r(new ShmFrameReader());
  r->base_ = static_cast<const uint8_t*>(p);
  r->bytes_ = bytes;
  const uint8_t* b = r->base_;
  const uint64_t header = Get32(b + 8), slots = Get32(b + 12), n = Get32(b + 16),
                 slot_bytes = Get32(b + 20);
  if (std::memcmp(b, kMagic, 4) != 0 || Get32(b + 4) != kVersion)
    return DataLoss(path + ": not a cvbar-render frame buffer (magic/version)");
  if (n < 1 || n > ShmSink::kMaxViewports || slots < 1 || slots > 16 ||
      header < kViewportTable + 16 * n || header + slots * slot_bytes > bytes)
    return DataLoss(path + ": header sizes do not fit the object's " + std::to_string(bytes) +
                    " bytes");
  for (uint64_t v = 0; v < n; ++v) {
    const uint8_t* e = b + kViewportTable + 16 * v;
    const uint64_t w = Get32(e), h = Get32(e + 4), stride = Get32(e + 8), off = Get32(e + 12);
    if (stride < 4 * w || off < kSlotHeader || off + stride * h > slot_bytes)
      return DataLoss(path + ": viewport " + std::to_string(v) + " does not fit its slot");
  }
  return r;
}

ShmFrameReader::~ShmFrameReader() {
  if (base_ != nullptr) munmap(const_cast<uint8_t*>(base_), bytes_);
}

Result<ShmFrame> ShmFrameReader::ReadLatest() const {
  const size_t header = Get32(base_ + 8), slots = Get32(base_ + 12), slot_bytes = Get32(base_ + 20);
  const int n = static_cast<int>(Get32(base_ + 16));
  for (int attempt = 0; attempt < 8; ++attempt) {
    const uint64_t latest = Load(base_ + kLatest);
    if (latest == 0) return Unavailable("no frame yet");
    if (latest > slots)
      return DataLoss("latest slot " + std::to_string(latest - 1) + " out of range");
    const uint8_t* slot = base_ + header + (latest - 1) * slot_bytes;
    const uint64_t before = Load(slot);
    if (before & 1) continue;
    ShmFrame f;
    std::memcpy(&f.frame_index, slot + 8, 8);
    f.viewports.resize(n);
    for (int v = 0; v < n; ++v) {
      const uint8_t* e = base_ + kViewportTable + 16 * v;
      ShmFrame::View& view = f.viewports[v];
      view.width = static_cast<int>(Get32(e));
      view.height = static_cast<int>(Get32(e + 4));
      const size_t stride = Get32(e + 8), row = size_t(4) * view.width;
      view.rgba.resize(row * view.height);
      for (int y = 0; y < view.height; ++y)
        std::memcpy(&view.rgba[y * row], slot + Get32(e + 12) + y * stride, row);
    }
    std::atomic_thread_fence(std::memory_order_acquire);
    if (Load(slot) == before) return f;
  }
  return Unavailable("the renderer overwrote the newest frame during every attempt");
}

}  // namespace cvbar
