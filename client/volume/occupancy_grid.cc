#include "client/volume/occupancy_grid.h"

#include <algorithm>

namespace cvbar {

OccupancyGrid OccupancyGrid::Build(const Volume& volume, int brick_size) {
  CVBAR_CHECK(brick_size >= 1);
  CVBAR_CHECK(volume.voxels.size() == volume.voxel_count());
  OccupancyGrid g;
  g.brick_size_ = brick_size;
  for (int a = 0; a < 3; ++a) g.dims_[a] = (volume.dims[a] + brick_size - 1) / brick_size;
  const size_t n = size_t(g.dims_[0]) * g.dims_[1] * g.dims_[2];
  g.min_.assign(n, 255);
  g.max_.assign(n, 0);
  const auto& d = volume.dims;
  // Scatter each voxel into every brick whose bordered range contains it:
  // voxel i is in brick floor(i / s) and, at a brick edge, its neighbour.
  for (int k = 0; k < d[2]; ++k) {
    const int bz0 = std::max(0, (k - 1) / brick_size),
              bz1 = std::min(g.dims_[2] - 1, (k + 1) / brick_size);
    for (int j = 0; j < d[1]; ++j) {
      const int by0 = std::max(0, (j - 1) / brick_size),
                by1 = std::min(g.dims_[1] - 1, (j + 1) / brick_size);
      const uint8_t* row = &volume.voxels[size_t(d[0]) * (size_t(j) + size_t(d[1]) * k)];
      for (int i = 0; i < d[0]; ++i) {
        const uint8_t v = row[i];
        const int bx0 = std::max(0, (i - 1) / brick_size),
                  bx1 = std::min(g.dims_[0] - 1, (i + 1) / brick_size);
        for (int bz = bz0; bz <= bz1; ++bz)
          for (int by = by0; by <= by1; ++by)
            for (int bx = bx0; bx <= bx1; ++bx) {
              const size_t b = bx + size_t(g.dims_[0]) * (by + size_t(g.dims_[1]) * bz);
              g.min_[b] = std::min(g.min_[b], v);
              g.max_[b] = std::max(g.max_[b], v);
            }
      }
    }
  }
  return g;
}

std::vector<uint8_t> OccupancyGrid::Occupied(const TransferFunction& tf) const {
  std::vector<uint8_t> occ(min_.size());
  for (size_t b = 0; b < min_.size(); ++b) {
    occ[b] = min_[b] <= max_[b] && tf.MaxAlpha(min_[b], max_[b]) > 0 ? 1 : 0;
  }
  return occ;
}

std::vector<uint8_t> OccupancyGrid::EmptyDistance(const TransferFunction& tf) const {
  return ChebyshevDistance(Occupied(tf), dims_);
}

std::array<float, 6> OccupancyGrid::OccupiedBounds(const TransferFunction& tf,
                                                   const std::array<int, 3>& volume_dims) const {
  const std::vector<uint8_t> occ = Occupied(tf);
  std::array<int, 3> lo = dims_, hi = {-1, -1, -1};
  for (int z = 0; z < dims_[2]; ++z)
    for (int y = 0; y < dims_[1]; ++y)
      for (int x = 0; x < dims_[0]; ++x) {
        if (!occ[x + size_t(dims_[0]) * (y + size_t(dims_[1]) * z)]) continue;
        const int c[3] = {x, y, z};
        for (int a = 0; a < 3; ++a) {
          lo[a] = std::min(lo[a], c[a]);
          hi[a] = std::max(hi[a], c[a]);
        }
      }
  std::array<float, 6> box = {1, 1, 1, 0, 0, 0};  // empty
  if (hi[0] < 0) return box;
  for (int a = 0; a < 3; ++a) {
    // A brick covers voxels [b s, (b + 1) s); a trilinear sample reads one
    // voxel beyond, which the brick's bordered range already includes.
    box[a] = float(lo[a] * brick_size_) / float(volume_dims[a]);
    box[3 + a] = std::min(1.0f, float((hi[a] + 1) * brick_size_) / float(volume_dims[a]));
  }
  return box;
}

double OccupancyGrid::OccupiedFraction(const TransferFunction& tf) const {
  std::vector<uint8_t> occ = Occupied(tf);
  size_t n = std::count(occ.begin(), occ.end(), uint8_t{1});
  return occ.empty() ? 0.0 : double(n) / double(occ.size());
}

std::vector<uint8_t> ChebyshevDistance(const std::vector<uint8_t>& occupied,
                                       const std::array<int, 3>& dims) {
  const size_t n = size_t(dims[0]) * dims[1] * dims[2];
  CVBAR_CHECK(occupied.size() == n);
  // The Chebyshev distance is separable: a 1D distance transform along x,
  // then a running min-of-max along y and z (exact for the L-infinity norm:
  // d(p) = min_q max(|dx|, |dy|, |dz|) = min over y/z offsets of
  // max(offset, dx-distance of that row)). Done as three 1D passes of the
  // "min over window of max(|offset|, f)" operator, each O(n * dim).
  std::vector<int> f(n);
  constexpr int kInf = 1 << 20;
  for (size_t i = 0; i < n; ++i) f[i] = occupied[i] ? 0 : kInf;
  auto pass = [&](int axis) {
    const int len = dims[axis];
    const size_t stride = axis == 0 ? 1 : axis == 1 ? size_t(dims[0]) : size_t(dims[0]) * dims[1];
    std::vector<int> line(len), out(len);
    for (size_t base = 0; base < n; ++base) {
      // Visit each line once: base must have coordinate 0 along `axis`.
      const size_t coord = (base / stride) % len;
      if (coord != 0) continue;
      for (int t = 0; t < len; ++t) line[t] = f[base + t * stride];
      for (int t = 0; t < len; ++t) {
        int best = line[t];
        for (int o = 1; o < best && o < len; ++o) {
          if (t - o >= 0) best = std::min(best, std::max(o, line[t - o]));
          if (t + o < len) best = std::min(best, std::max(o, line[t + o]));
        }
        out[t] = best;
      }
      for (int t = 0; t < len; ++t) f[base + t * stride] = out[t];
    }
  };
  pass(0);
  pass(1);
  pass(2);
  std::vector<uint8_t> d(n);
  for (size_t i = 0; i < n; ++i) d[i] = static_cast<uint8_t>(std::min(f[i], 255));
  return d;
}

}  // namespace cvbar
