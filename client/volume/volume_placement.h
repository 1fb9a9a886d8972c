// VolumeInfo and VolumePlacement: what a volume is (grid, voxel size,
// anatomical orientation) and where its box sits in the world, with the maps
// between the unit texture cube and the world that the renderer and the
// brick scheduler share. No GPU types: the brick layer plans with these.
//
// Placement: the box's size is the physical extent (dims * spacing, metres)
// times `scale`, centred at center_in_world. NIfTI volumes with an
// anatomical orientation are turned so the subject faces the viewer: the
// subject's superior is world +y, anterior world +z (towards the viewer),
// and so the subject's left is world +x. Raw volumes map index axes i, j, k
// onto world x, y, z. `world_from_volume` rotates the box about its centre
// after that.
//
//   const Eigen::Matrix4d m = WorldFromTexture(info, {.scale = 1.5});
//   const Eigen::Vector3d centre = (m * Eigen::Vector4d(0.5, 0.5, 0.5, 1)).head<3>();
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>

#include "server/base/status.h"

namespace cvbar {

struct VolumeInfo {
  std::array<int, 3> dims = {0, 0, 0};
  Eigen::Vector3d spacing_m = Eigen::Vector3d::Constant(0.001);
  Eigen::Matrix3d ras_from_index = Eigen::Matrix3d::Identity();
  bool anatomical = false;
  std::string name;
};

struct VolumePlacement {
  Eigen::Vector3d center_in_world = Eigen::Vector3d::Zero();  // half in front of the canvas
  double scale = 1.0;
  Eigen::Quaterniond world_from_volume = Eigen::Quaterniond::Identity();
  // scale > 0 and finite, centre finite.
  Status Check() const;
};

// Affine map of the unit texture cube [0,1]^3 onto the placed box in the world.
Eigen::Matrix4d WorldFromTexture(const VolumeInfo& info, const VolumePlacement& placement);
// A ray step (or slice spacing) of step_voxels in metres: the smallest voxel
// edge times the placement's scale times step_voxels.
double StepMetres(const VolumeInfo& info, const VolumePlacement& placement, double step_voxels);
// The eight corners of the placed box, world frame.
std::array<Eigen::Vector3d, 8> BoxCorners(const VolumeInfo& info, const VolumePlacement& placement);

}  // namespace cvbar
