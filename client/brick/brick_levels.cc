// ReadLevel, ReadLookLevel and IsBrickStorePath (brick_levels.h).
#include "client/brick/brick_levels.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <vector>

namespace cvbar {

Result<Volume> ReadLevel(const BrickStore& store, int top) {
  CVBAR_CHECK(top >= 0 && top < store.level_count());
  const LevelEntry& le = store.level(top);
  const int n = store.brick_edge(), e = n + 2;
  const bool wide = store.voxel_type() == BrickVoxelType::kU16;
  Volume v;
  v.dims = {le.dims[0], le.dims[1], le.dims[2]};
  const FileHeader& h = store.header();
  const double f = std::ldexp(1.0, top);
  v.spacing_m = Eigen::Vector3d(h.spacing_m[0], h.spacing_m[1], h.spacing_m[2]) * f;
  v.ras_from_index =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(h.ras_from_index) * f;
  v.anatomical = h.anatomical != 0;
  v.window_low = h.window_low;
  v.window_high = h.window_high;
  v.source = store.path();
  v.voxels.assign(v.voxel_count(), 0);
  if (wide) v.voxels16.assign(v.voxel_count(), 0);
  std::vector<uint8_t> raw;
  for (int bz = 0; bz < le.grid[2]; ++bz)
    for (int by = 0; by < le.grid[1]; ++by)
      for (int bx = 0; bx < le.grid[0]; ++bx) {
        CVBAR_RETURN_IF_ERROR(store.ReadBrick(top, bx, by, bz, &raw));
        for (int z = 0; z < n && bz * n + z < v.dims[2]; ++z)
          for (int y = 0; y < n && by * n + y < v.dims[1]; ++y)
            for (int x = 0; x < n && bx * n + x < v.dims[0]; ++x) {
              const size_t src = size_t(x + 1) + e * (size_t(y + 1) + e * size_t(z + 1));
              const size_t dst = size_t(bx * n + x) +
                                 v.dims[0] * (size_t(by * n + y) + v.dims[1] * size_t(bz * n + z));
              if (wide) {
                uint16_t w;
                std::memcpy(&w, &raw[2 * src], 2);
                v.voxels16[dst] = w;
                v.voxels[dst] = uint8_t((w + 128) / 257);
              } else {
                v.voxels[dst] = raw[src];
              }
            }
      }
  return v;
}

Result<Volume> ReadLookLevel(const BrickStore& store, size_t max_voxels) {
  int level = store.level_count() - 1;
  while (level > 0) {
    const LevelEntry& le = store.level(level - 1);
    if (size_t(le.dims[0]) * le.dims[1] * le.dims[2] > max_voxels) break;
    --level;
  }
  return ReadLevel(store, level);
}

bool IsBrickStorePath(const std::string& path) {
  if (path.size() >= 5 && path.compare(path.size() - 5, 5, ".cvbs") == 0) return true;
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  return in.read(magic, 4) && std::memcmp(magic, kBrickStoreMagic, 4) == 0;
}

}  // namespace cvbar
