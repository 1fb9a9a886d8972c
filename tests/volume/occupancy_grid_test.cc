// Empty-space skipping data: brick min/max, visibility under a transfer
// function and the Chebyshev distance field, against brute force.
#include "client/volume/occupancy_grid.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <vector>

#include "client/volume/transfer_function.h"

namespace cvbar {
namespace {

Volume MakeVolume(std::array<int, 3> dims) {
  Volume v;
  v.dims = dims;
  v.voxels.assign(v.voxel_count(), 0);
  return v;
}

std::vector<uint8_t> BruteChebyshev(const std::vector<uint8_t>& occ, std::array<int, 3> d) {
  std::vector<uint8_t> out(occ.size(), 255);
  for (int z = 0; z < d[2]; ++z)
    for (int y = 0; y < d[1]; ++y)
      for (int x = 0; x < d[0]; ++x) {
        int best = 255;
        for (int qz = 0; qz < d[2]; ++qz)
          for (int qy = 0; qy < d[1]; ++qy)
            for (int qx = 0; qx < d[0]; ++qx)
              if (occ[qx + d[0] * (qy + d[1] * qz)])
                best = std::min(best,
                                std::max({std::abs(x - qx), std::abs(y - qy), std::abs(z - qz)}));
        out[x + d[0] * (y + d[1] * z)] = static_cast<uint8_t>(best);
      }
  return out;
}

TEST(OccupancyGrid, MinMaxIncludesOneVoxelBorder) {
  Volume v = MakeVolume({16, 8, 8});
  // One bright voxel at x = 8: first voxel of brick 1, border of brick 0.
  v.voxels[8 + 16 * (3 + 8 * 3)] = 200;
  OccupancyGrid g = OccupancyGrid::Build(v, 8);
  EXPECT_EQ(g.dims(), (std::array<int, 3>{2, 1, 1}));
  EXPECT_EQ(g.max(0), 200);  // border voxel seen by brick 0's trilinear samples
  EXPECT_EQ(g.max(1), 200);
  EXPECT_EQ(g.min(1), 0);
  // At x = 10 only brick 1 can read it.
  Volume w = MakeVolume({16, 8, 8});
  w.voxels[10 + 16 * (3 + 8 * 3)] = 200;
  OccupancyGrid h = OccupancyGrid::Build(w, 8);
  EXPECT_EQ(h.max(0), 0);
  EXPECT_EQ(h.max(1), 200);
}

TEST(OccupancyGrid, VisibilityFollowsTransferFunction) {
  Volume v = MakeVolume({24, 24, 24});
  for (int k = 0; k < 24; ++k)
    for (int j = 0; j < 24; ++j)
      for (int i = 16; i < 24; ++i) v.voxels[i + 24 * (j + 24 * k)] = 100;
  OccupancyGrid g = OccupancyGrid::Build(v, 8);
  // Opaque only above 150: nothing visible.
  TransferFunction high = TransferFunction::FromPoints(
      {{0.0, {1, 1, 1, 0}}, {150 / 255.0, {1, 1, 1, 0}}, {151 / 255.0, {1, 1, 1, 1}}});
  EXPECT_EQ(g.OccupiedFraction(high), 0.0);
  std::vector<uint8_t> none = g.EmptyDistance(high);
  EXPECT_TRUE(std::all_of(none.begin(), none.end(), [](uint8_t d) { return d == 255; }));
  // Visible from 90: the x = 16..23 slab of bricks (and the border of x = 8..15).
  TransferFunction mid = TransferFunction::FromPoints(
      {{0.0, {1, 1, 1, 0}}, {90 / 255.0, {1, 1, 1, 0}}, {91 / 255.0, {1, 1, 1, 1}}});
  std::vector<uint8_t> occ = g.Occupied(mid);
  for (int bz = 0; bz < 3; ++bz)
    for (int by = 0; by < 3; ++by) {
      EXPECT_EQ(occ[0 + 3 * (by + 3 * bz)], 0);
      EXPECT_EQ(occ[1 + 3 * (by + 3 * bz)], 1);
      EXPECT_EQ(occ[2 + 3 * (by + 3 * bz)], 1);
    }
  std::vector<uint8_t> dist = g.EmptyDistance(mid);
  EXPECT_EQ(dist[0], 1);
  EXPECT_EQ(dist[1], 0);
}

TEST(OccupancyGrid, ChebyshevDistanceMatchesBruteForce) {
  const std::array<int, 3> d = {9, 7, 5};
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<uint8_t> occ(9 * 7 * 5, 0);
    const int n = trial % 4;  // 0..3 occupied cells, 0 = none
    for (int i = 0; i < n; ++i) occ[std::rand() % occ.size()] = 1;
    EXPECT_EQ(ChebyshevDistance(occ, d), BruteChebyshev(occ, d)) << "trial " << trial;
  }
}

TEST(TransferFunction, InterpolatesAndCorrectsOpacity) {
  TransferFunction tf =
      TransferFunction::FromPoints({{0.0, {0, 0, 0, 0}}, {1.0, {1, 0.5f, 0.25f, 0.5f}}});
  EXPECT_NEAR(tf.entries()[0].w(), 0.0f, 1e-6);
  EXPECT_NEAR(tf.entries()[255].x(), 1.0f, 1e-6);
  EXPECT_NEAR(tf.entries()[51].w(), 0.1f, 1e-6);  // 51/255 * 0.5
  EXPECT_NEAR(tf.MaxAlpha(0, 51), 0.1f, 1e-6);
  // Two half steps let through as much as one full step.
  TransferFunction half = tf.ForStep(0.5);
  const float a = half.entries()[255].w();
  EXPECT_NEAR(1 - (1 - a) * (1 - a), 0.5, 1e-6);
  EXPECT_NEAR(half.entries()[255].y(), 0.5f, 1e-6);  // colour untouched
  // The default head TF keeps air transparent and the brain visible.
  TransferFunction head = TransferFunction::MriHead();
  EXPECT_EQ(head.MaxAlpha(0, 20), 0.0f);
  EXPECT_GT(head.MaxAlpha(100, 120), head.MaxAlpha(40, 60));
}

TEST(OccupancyGrid, OccupiedBoundsCoverTheVisibleBricksOnly) {
  Volume v = MakeVolume({32, 24, 20});
  v.voxels[12 + 32 * (5 + 24 * 17)] = 200;  // brick (1, 0, 2); border of none other
  v.voxels[20 + 32 * (9 + 24 * 3)] = 200;   // brick (2, 1, 0)
  OccupancyGrid g = OccupancyGrid::Build(v, 8);
  const TransferFunction tf = TransferFunction::FromPoints(
      {{0.0, {1, 1, 1, 0}}, {150 / 255.0, {1, 1, 1, 0}}, {151 / 255.0, {1, 1, 1, 1}}});
  const std::array<float, 6> box = g.OccupiedBounds(tf, v.dims);
  EXPECT_FLOAT_EQ(box[0], 8.0f / 32);  // x: bricks 1..2 -> voxels 8..24
  EXPECT_FLOAT_EQ(box[3], 24.0f / 32);
  EXPECT_FLOAT_EQ(box[1], 0.0f);  // y: bricks 0..1 -> voxels 0..16
  EXPECT_FLOAT_EQ(box[4], 16.0f / 24);
  EXPECT_FLOAT_EQ(box[2], 0.0f);  // z: bricks 0..2 -> voxels 0..20 (clamped to the volume)
  EXPECT_FLOAT_EQ(box[5], 1.0f);
  // Nothing visible: an empty box (lo > hi), so every ray misses.
  const TransferFunction none = TransferFunction::FromPoints(
      {{0.0, {1, 1, 1, 0}}, {250 / 255.0, {1, 1, 1, 0}}, {251 / 255.0, {1, 1, 1, 1}}});
  const std::array<float, 6> empty = g.OccupiedBounds(none, v.dims);
  for (int a = 0; a < 3; ++a) EXPECT_GT(empty[a], empty[3 + a]);
}

}  // namespace
}  // namespace cvbar
