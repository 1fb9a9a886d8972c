// The scene of the texture-slicing tests (slice_test.cc) and of their
// timings in render_bench.cc: a gradient ball, seen in stereo at 160 x 120
// from a head off the canvas axis, the volume turned and moved a little.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>

#include "client/render/volume_renderer.h"
#include "client/volume/volume.h"

namespace cvbar {

constexpr int kSliceSceneW = 160, kSliceSceneH = 120;

// A 64 x 56 x 48 volume of 3 mm voxels (unequal axes catch swapped axes)
// holding a ball of radius 7 cm whose value falls from 0.55 at the centre to
// 0.2 at its surface: under MriHead a faint rind around a dense shell.
inline Volume GradientBall() {
  Volume v;
  v.dims = {64, 56, 48};
  v.spacing_m = Eigen::Vector3d::Constant(0.003);
  v.voxels.assign(v.voxel_count(), 0);
  v.source = "gradient ball";
  const Eigen::Vector3d c = 0.5 * v.extent_m();
  for (int k = 0; k < v.dims[2]; ++k)
    for (int j = 0; j < v.dims[1]; ++j)
      for (int i = 0; i < v.dims[0]; ++i) {
        const Eigen::Vector3d p =
            (Eigen::Vector3d(i, j, k) + Eigen::Vector3d::Constant(0.5)) * 0.003;
        const double r = (p - c).norm() / 0.07;
        if (r < 1)
          v.voxels[i + size_t(v.dims[0]) * (j + size_t(v.dims[1]) * k)] =
              uint8_t(std::lround(255 * (0.55 - 0.35 * r)));
      }
  return v;
}

// The head of the distant view, off the canvas axis.
inline Eigen::Vector3d SliceSceneHead() { return {0.05, 0.03, 0.6}; }

// The volume scaled by `scale`, centred at `center`, turned 0.3 rad.
inline SceneState SliceScene(double scale = 1.0,
                             const Eigen::Vector3d& center = {0.01, -0.005, -0.04}) {
  SceneState scene;
  scene.volume.center_in_world = center;
  scene.volume.scale = scale;
  scene.volume.world_from_volume = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0, 1, 0.2).normalized());
  return scene;
}

}  // namespace cvbar
