// The downsampling pyramid and the brick encoding of the brick writer
// (brick_pyramid.h): LevelBuilder cuts each level's rows of bricks and
// averages its slices into the next level.
#include "client/brick/brick_pyramid.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <deque>

namespace cvbar {
namespace brick_internal {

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

namespace {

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

}  // namespace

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

template Status WriteLevels<uint8_t>(SliceSource& source, Output& out, Progress& progress);
template Status WriteLevels<uint16_t>(SliceSource& source, Output& out, Progress& progress);

}  // namespace brick_internal
}  // namespace cvbar
