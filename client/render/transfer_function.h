// TransferFunction: maps a normalised voxel value (0..1, the Volume's u8
// divided by 255) to emitted colour and opacity.
//
// 256 entries, one per u8 voxel value (the shader takes the nearest entry of
// the trilinearly filtered value); colours are straight (not
// premultiplied) RGB in 0..1, and alpha is the opacity of one reference step
// of one voxel. ForStep() converts alpha to a different ray step (opacity
// correction a' = 1 - (1 - a)^step), done once on the CPU so the shader only
// composites. Built from piecewise-linear control points:
//
//   TransferFunction tf = TransferFunction::FromPoints({
//       {0.10, {0, 0, 0, 0}}, {0.30, {1, 0.8, 0.7, 0.02}}, {1.0, {1, 1, 1, 0.2}}});
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

class TransferFunction {
 public:
  static constexpr int kEntries = 256;
  struct Point {
    double value;          // normalised voxel value 0..1
    Eigen::Vector4f rgba;  // straight colour, alpha per voxel step
  };

  // All zero (fully transparent).
  TransferFunction();
  // Control points sorted by value; before the first and after the last the
  // end points hold. Bug (check) if empty or unsorted.
  static TransferFunction FromPoints(const std::vector<Point>& points);
  // For T1-weighted MRI heads such as Colin27 normalised by min/max: air and
  // noise transparent, skin and soft tissue faint, grey matter pink, white
  // matter brighter and denser.
  static TransferFunction MriHead();

  const std::array<Eigen::Vector4f, kEntries>& entries() const { return entries_; }
  // Alpha corrected for a ray step of `step_voxels` (> 0) voxels.
  TransferFunction ForStep(double step_voxels) const;
  // Largest alpha over the entries [lo, hi] (u8 values, lo <= hi).
  float MaxAlpha(int lo, int hi) const;

 private:
  std::array<Eigen::Vector4f, kEntries> entries_;
};

}  // namespace cvbar
