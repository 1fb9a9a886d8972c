// Rigid3d: the one rigid transform type of cvbar, named by the two frames it
// maps between.
//
// Convention. A variable `a_from_b` maps coordinates in frame b to frame a:
//   x_in_a = a_from_b * x_in_b = a_from_b.rotation * x_in_b + a_from_b.translation
// so `a_from_b.translation` is b's origin expressed in a, and transforms
// compose by matching inner names: a_from_c = a_from_b * b_from_c. The
// rotation is a unit quaternion stored (w, x, y, z) on the wire and in files.
// Metres everywhere.
//
// Every pose in the system is one of these: camera_from_world (rig files),
// world_from_object (tracked objects, filters, histories, the wire),
// parent_from_node / world_from_node (the world model), world_from_body
// (Kabsch fits), world_from_prop (the synthetic rig's ground truth).
//
//   Rigid3d world_from_head(q, Eigen::Vector3d(0, 0, 0.6));
//   Eigen::Vector3d eye_in_world = world_from_head * Eigen::Vector3d(-0.032, 0, 0);
//   Rigid3d head_from_world = world_from_head.Inverse();
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace cvbar {

struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t) : rotation(r), translation(t) {}
  static Rigid3d Translation(const Eigen::Vector3d& t) {
    return Rigid3d(Eigen::Quaterniond::Identity(), t);
  }
  // From a rotation matrix (orthonormal, det +1) and a translation.
  static Rigid3d FromMatrix(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
    return Rigid3d(Eigen::Quaterniond(R).normalized(), t);
  }

  // Maps a point: rotation * x + translation.
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  // a_from_b * b_from_c = a_from_c.
  Rigid3d operator*(const Rigid3d& b_from_c) const {
    return Rigid3d((rotation * b_from_c.rotation).normalized(),
                   rotation * b_from_c.translation + translation);
  }
  // b_from_a for this a_from_b.
  Rigid3d Inverse() const {
    const Eigen::Quaterniond inv = rotation.conjugate();
    return Rigid3d(inv, -(inv * translation));
  }

  Eigen::Matrix3d RotationMatrix() const { return rotation.toRotationMatrix(); }
  // As an Eigen transform, for code that composes many points with a matrix.
  Eigen::Isometry3d ToIsometry() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = RotationMatrix();
    T.translation() = translation;
    return T;
  }
  // [R | t], 3x4, for projection matrices.
  Eigen::Matrix<double, 3, 4> ToMatrix3x4() const {
    Eigen::Matrix<double, 3, 4> m;
    m.leftCols<3>() = RotationMatrix();
    m.col(3) = translation;
    return m;
  }
};

}  // namespace cvbar
