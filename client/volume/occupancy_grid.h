// OccupancyGrid: coarse bricks of a volume for empty-space skipping.
//
// The volume is cut into bricks of brick_size^3 voxels. Each brick records
// the min and max voxel value of its voxels plus a one-voxel border (what a
// trilinear sample inside the brick can read). Against a transfer function a
// brick is occupied when any value in [min, max] has alpha > 0; it is then
// certain that every sample inside an unoccupied brick contributes nothing.
// The ray marcher reads, per brick, the Chebyshev distance (in bricks) to the
// nearest occupied brick: 0 means "sample here", d > 0 means the cube of
// (2d - 1)^3 bricks centred on this one is empty, so the ray can leap to
// that cube's exit. Distances saturate at 255.
//
//   OccupancyGrid grid = OccupancyGrid::Build(volume, 8);
//   std::vector<uint8_t> dist = grid.EmptyDistance(tf);  // grid.dims() order, x fastest
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "client/volume/transfer_function.h"
#include "client/volume/volume.h"

namespace cvbar {

class OccupancyGrid {
 public:
  // brick_size >= 1 (bug otherwise). O(voxels).
  static OccupancyGrid Build(const Volume& volume, int brick_size);

  int brick_size() const { return brick_size_; }
  const std::array<int, 3>& dims() const { return dims_; }
  size_t brick_count() const { return min_.size(); }
  uint8_t min(size_t brick) const { return min_[brick]; }
  uint8_t max(size_t brick) const { return max_[brick]; }

  // 1 for bricks where the transfer function has alpha > 0 somewhere in the
  // brick's value range, else 0.
  std::vector<uint8_t> Occupied(const TransferFunction& tf) const;
  // Chebyshev distance to the nearest occupied brick (0 = occupied); 255
  // everywhere when nothing is occupied.
  std::vector<uint8_t> EmptyDistance(const TransferFunction& tf) const;
  // Bounding box of the occupied bricks in texture coordinates [0,1]^3
  // (lo, hi per axis): every sample outside it contributes nothing, so rays
  // are clipped to it. lo > hi (an empty box) when nothing is occupied.
  std::array<float, 6> OccupiedBounds(const TransferFunction& tf,
                                      const std::array<int, 3>& volume_dims) const;
  // Fraction of bricks occupied under tf (for logs and benchmarks).
  double OccupiedFraction(const TransferFunction& tf) const;

 private:
  int brick_size_ = 8;
  std::array<int, 3> dims_ = {0, 0, 0};
  std::vector<uint8_t> min_, max_;
};

// Chebyshev distance transform of a binary grid (x fastest), saturating at 255.
std::vector<uint8_t> ChebyshevDistance(const std::vector<uint8_t>& occupied,
                                       const std::array<int, 3>& dims);

}  // namespace cvbar
