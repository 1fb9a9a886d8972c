#include "client/render/volume_source.h"

#include <cmath>

#include "server/base/log.h"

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

Result<std::unique_ptr<TextureVolumeSource>> TextureVolumeSource::Create(const VulkanDevice& device,
                                                                         Volume volume,
                                                                         int brick_size) {
  CVBAR_CHECK(volume.voxels.size() == volume.voxel_count() && volume.voxel_count() > 0);
  std::unique_ptr<TextureVolumeSource> src(new TextureVolumeSource(device));
  src->info_.dims = volume.dims;
  src->info_.spacing_m = volume.spacing_m;
  src->info_.ras_from_index = volume.ras_from_index;
  src->info_.anatomical = volume.anatomical;
  src->info_.name = volume.source;
  src->grid_ = OccupancyGrid::Build(volume, brick_size);

  // 16-bit sources stay 16 bits (R16_UNORM); the shader samples either as
  // a normalised float.
  const bool wide = volume.voxels16.size() == volume.voxel_count();
  const bool colour = volume.rgba.size() == 4 * volume.voxel_count();
  CVBAR_ASSIGN_OR_RETURN(src->texture_,
                         VulkanImageBuilder(device)
                             .Extent3D(volume.dims[0], volume.dims[1], volume.dims[2])
                             .Format(colour ? VK_FORMAT_R8G8B8A8_UNORM
                                     : wide ? VK_FORMAT_R16_UNORM
                                            : VK_FORMAT_R8_UNORM)
                             .Usage(VK_IMAGE_USAGE_SAMPLED_BIT)
                             .Build());
  if (colour) {
    CVBAR_RETURN_IF_ERROR(src->texture_.Upload(device, volume.rgba.data(), volume.rgba.size()));
  } else if (wide) {
    CVBAR_RETURN_IF_ERROR(src->texture_.Upload(device, volume.voxels16.data(),
                                               volume.voxels16.size() * sizeof(uint16_t)));
  } else {
    CVBAR_RETURN_IF_ERROR(src->texture_.Upload(device, volume.voxels.data(), volume.voxels.size()));
  }
  const auto& g = src->grid_.dims();
  CVBAR_ASSIGN_OR_RETURN(src->distance_, VulkanImageBuilder(device)
                                             .Extent3D(g[0], g[1], g[2])
                                             .Format(VK_FORMAT_R8_UINT)
                                             .Usage(VK_IMAGE_USAGE_SAMPLED_BIT)
                                             .Build());
  CVBAR_ASSIGN_OR_RETURN(src->linear_, VulkanSamplerBuilder(device).Linear(true).Build());
  CVBAR_ASSIGN_OR_RETURN(src->nearest_, VulkanSamplerBuilder(device).Linear(false).Build());
  // Until a transfer function arrives everything counts as visible.
  std::vector<uint8_t> zeros(src->grid_.brick_count(), 0);
  CVBAR_RETURN_IF_ERROR(src->distance_.Upload(device, zeros.data(), zeros.size()));
  src->occupied_fraction_ = 1.0;
  return src;
}

Status TextureVolumeSource::SetTransferFunction(const TransferFunction& tf) {
  std::vector<uint8_t> dist = grid_.EmptyDistance(tf);
  occupied_fraction_ = grid_.OccupiedFraction(tf);
  occupied_box_ = grid_.OccupiedBounds(tf, info_.dims);
  CVBAR_LOG(kDebug, "render", "empty-space grid %dx%dx%d bricks of %d^3, %.1f%% visible",
            grid_.dims()[0], grid_.dims()[1], grid_.dims()[2], grid_.brick_size(),
            100.0 * occupied_fraction_);
  return distance_.Upload(device_, dist.data(), dist.size());
}

VolumeBindings TextureVolumeSource::bindings() const {
  VolumeBindings b;
  b.volume_view = texture_.view();
  b.volume_sampler = linear_.handle();
  b.distance_view = distance_.view();
  b.distance_sampler = nearest_.handle();
  b.grid_dims = grid_.dims();
  b.brick_size = grid_.brick_size();
  b.occupied_box = occupied_box_;
  b.colour = texture_.format() == VK_FORMAT_R8G8B8A8_UNORM;
  return b;
}

}  // namespace cvbar
