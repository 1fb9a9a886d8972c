#include "client/volume/volume_placement.h"

#include <cmath>

namespace cvbar {

Status VolumePlacement::Check() const {
  if (!(scale > 0) || !std::isfinite(scale)) return InvalidArgument("placement.scale: must be > 0");
  if (!center_in_world.allFinite()) return InvalidArgument("placement.center_in_world: not finite");
  return OkStatus();
}

double StepMetres(const VolumeInfo& info, const VolumePlacement& placement, double step_voxels) {
  return info.spacing_m.minCoeff() * placement.scale * step_voxels;
}

Eigen::Matrix4d WorldFromTexture(const VolumeInfo& info, const VolumePlacement& placement) {
  // Index axes -> world directions.
  Eigen::Matrix3d world_from_index = Eigen::Matrix3d::Identity();
  if (info.anatomical) {
    Eigen::Matrix3d world_from_ras;
    world_from_ras << -1, 0, 0,  // world x = subject's left
        0, 0, 1,                 // world y = superior
        0, 1, 0;                 // world z = anterior (towards the viewer)
    world_from_index = world_from_ras * info.ras_from_index;
  }
  const Eigen::Vector3d extent(info.dims[0] * info.spacing_m.x(), info.dims[1] * info.spacing_m.y(),
                               info.dims[2] * info.spacing_m.z());
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 3>(0, 0) = placement.world_from_volume.toRotationMatrix() * world_from_index *
                        (extent * placement.scale).asDiagonal();
  // Texture (0.5, 0.5, 0.5) lands on the centre.
  m.block<3, 1>(0, 3) =
      placement.center_in_world - m.block<3, 3>(0, 0) * Eigen::Vector3d::Constant(0.5);
  return m;
}

std::array<Eigen::Vector3d, 8> BoxCorners(const VolumeInfo& info,
                                          const VolumePlacement& placement) {
  const Eigen::Matrix4d m = WorldFromTexture(info, placement);
  std::array<Eigen::Vector3d, 8> c;
  for (int i = 0; i < 8; ++i) {
    Eigen::Vector4d t(i & 1, (i >> 1) & 1, (i >> 2) & 1, 1);
    c[i] = (m * t).head<3>();
  }
  return c;
}

}  // namespace cvbar
