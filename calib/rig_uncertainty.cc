#include "calib/rig_uncertainty.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <cmath>

namespace cvbar {
namespace {

// Pixel of a rig-frame point in one camera.
struct PointProjection {
  template <typename T>
  bool operator()(const T* intrinsics, const T* camera_from_rig, const T* point, T* pixel) const {
    T in_camera[3];
    TransformPose6(camera_from_rig, point, in_camera);
    return ProjectPinhole9(intrinsics, in_camera, pixel);
  }
};

using PointProjectionCost =
    ceres::AutoDiffCostFunction<PointProjection, 2, kIntrinsicCount, kPoseCount, 3>;

struct Jacobians {
  Eigen::Vector2d pixel;
  Eigen::Matrix<double, 2, kIntrinsicCount, Eigen::RowMajor> by_intrinsics;
  Eigen::Matrix<double, 2, kPoseCount, Eigen::RowMajor> by_pose;
  Eigen::Matrix<double, 2, 3, Eigen::RowMajor> by_point;
};

bool Differentiate(const BaCamera& c, const Eigen::Vector3d& point_in_rig, Jacobians* j) {
  const PointProjectionCost cost(new PointProjection);
  const Intrinsics9 in = c.intrinsics;
  const Pose6 pose = ToPose6(c.camera_from_rig);
  const double* params[3] = {in.data(), pose.data(), point_in_rig.data()};
  double* jac[3] = {j->by_intrinsics.data(), j->by_pose.data(), j->by_point.data()};
  return cost.Evaluate(params, j->pixel.data(), jac);
}

bool InImage(const BaCamera& c, const Eigen::Vector2d& px) {
  return px.x() >= 0 && px.y() >= 0 && px.x() <= c.image_size.width - 1 &&
         px.y() <= c.image_size.height - 1;
}

// Reprojection residual of a free point, for the triangulation.
struct PointResidual {
  PointResidual(const BaCamera& c, const Eigen::Vector2d& observed)
      : intrinsics(c.intrinsics), pose(ToPose6(c.camera_from_rig)), observed(observed) {}
  template <typename T>
  bool operator()(const T* point, T* residual) const {
    T in[kIntrinsicCount], p[kPoseCount], pixel[2];
    for (int i = 0; i < kIntrinsicCount; ++i) in[i] = T(intrinsics(i));
    for (int i = 0; i < kPoseCount; ++i) p[i] = T(pose(i));
    if (!PointProjection()(in, p, point, pixel)) return false;
    residual[0] = pixel[0] - T(observed.x());
    residual[1] = pixel[1] - T(observed.y());
    return true;
  }
  Intrinsics9 intrinsics;
  Pose6 pose;
  Eigen::Vector2d observed;
};

}  // namespace

double PointUncertainty::RadiusMm() const { return 1000.0 * std::sqrt(covariance.trace()); }

double PointUncertainty::WorstAxisMm() const {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(covariance);
  return 1000.0 * std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
}

Result<PointUncertainty> TriangulationUncertainty(const BaResult& ba,
                                                  const Eigen::Vector3d& point_in_rig) {
  const int per = BaResult::CameraParameterCount();
  const int n_cam = static_cast<int>(ba.cameras.size());
  if (ba.covariance.rows() < n_cam * per)
    return FailedPrecondition("uncertainty: the calibration has no covariance");
  std::vector<Jacobians> seen;
  std::vector<int> which;
  for (int c = 0; c < n_cam; ++c) {
    Jacobians j;
    if (Differentiate(ba.cameras[c], point_in_rig, &j) && InImage(ba.cameras[c], j.pixel)) {
      seen.push_back(j);
      which.push_back(c);
    }
  }
  PointUncertainty u;
  u.point_in_rig = point_in_rig;
  u.cameras = static_cast<int>(seen.size());
  if (seen.size() < 2) return FailedPrecondition("uncertainty: fewer than 2 cameras see the point");
  const int rows = 2 * u.cameras;
  Eigen::MatrixXd jx(rows, 3), jtheta = Eigen::MatrixXd::Zero(rows, n_cam * per);
  for (int k = 0; k < u.cameras; ++k) {
    jx.block(2 * k, 0, 2, 3) = seen[k].by_point;
    jtheta.block(2 * k, which[k] * per, 2, kIntrinsicCount) = seen[k].by_intrinsics;
    jtheta.block(2 * k, which[k] * per + kIntrinsicCount, 2, kPoseCount) = seen[k].by_pose;
  }
  const Eigen::MatrixXd a = -(jx.transpose() * jx).ldlt().solve(jx.transpose() * jtheta);
  u.covariance = a * ba.covariance.topLeftCorner(n_cam * per, n_cam * per) * a.transpose();
  return u;
}

Eigen::Vector3d WorkingPoint(const std::vector<BaCamera>& cameras, double distance_m) {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero(), axis = Eigen::Vector3d::Zero();
  for (const BaCamera& c : cameras) {
    const Rigid3d rig_from_camera = c.camera_from_rig.Inverse();
    centroid += rig_from_camera.translation;
    axis += rig_from_camera.rotation * Eigen::Vector3d::UnitZ();
  }
  centroid /= static_cast<double>(cameras.size());
  return centroid + distance_m * axis.normalized();
}

cv::Mat ProjectionUncertaintyMap(const BaResult& ba, int camera, double distance_m, int step_px) {
  const BaCamera& c = ba.cameras[static_cast<size_t>(camera)];
  const int per = BaResult::CameraParameterCount();
  const int cols = (c.image_size.width + step_px - 1) / step_px;
  const int rows = (c.image_size.height + step_px - 1) / step_px;
  cv::Mat map(rows, cols, CV_32F, cv::Scalar(0));
  const int views = static_cast<int>(ba.rig_from_board.size());
  if (ba.covariance.rows() != ba.BoardOffset(views)) return map;
  // The parameters a board-fixed point's projection depends on: the
  // camera's intrinsics and pose, then every used board's pose.
  std::vector<int> index;
  for (int i = 0; i < per; ++i) index.push_back(camera * per + i);
  std::vector<int> used;
  for (int v = 0; v < views; ++v)
    if (ba.view_used[static_cast<size_t>(v)]) used.push_back(v);
  for (int v : used)
    for (int i = 0; i < kPoseCount; ++i) index.push_back(ba.BoardOffset(v) + i);
  const int n = static_cast<int>(index.size());
  Eigen::MatrixXd sigma(n, n);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b) sigma(a, b) = ba.covariance(index[a], index[b]);
  const CameraModel model = CameraModelOf(c);
  const Rigid3d rig_from_camera = c.camera_from_rig.Inverse();
  for (int r = 0; r < rows; ++r) {
    for (int q = 0; q < cols; ++q) {
      const Eigen::Vector2d px(std::min(q * step_px + step_px / 2, c.image_size.width - 1),
                               std::min(r * step_px + step_px / 2, c.image_size.height - 1));
      const Eigen::Vector2d ideal = model.UndistortPixel(px);
      const Eigen::Vector3d ray =
          (model.K.inverse() * Eigen::Vector3d(ideal.x(), ideal.y(), 1)).normalized();
      const Eigen::Vector3d in_rig = rig_from_camera * (distance_m * ray);
      // Projected through board v: pixel = project(in, camera_from_rig *
      // rig_from_board_v * p_v), p_v the point in board v's frame. At the
      // solution every board gives the same pixel and the same derivative
      // by the camera; board v's pose moves the point rigidly.
      Jacobians j;
      const bool ok = Differentiate(c, in_rig, &j);
      Eigen::MatrixXd jbar = Eigen::MatrixXd::Zero(2, n);
      jbar.block(0, 0, 2, kIntrinsicCount) = j.by_intrinsics;
      jbar.block(0, kIntrinsicCount, 2, kPoseCount) = j.by_pose;
      for (size_t k = 0; k < used.size() && ok; ++k) {
        const Rigid3d& rig_from_board = ba.rig_from_board[static_cast<size_t>(used[k])];
        const Pose6 pose = ToPose6(rig_from_board);
        const Eigen::Vector3d in_board = rig_from_board.Inverse() * in_rig;
        Eigen::Matrix<double, 3, kPoseCount> by_board;
        for (int i = 0; i < kPoseCount; ++i) {  // central differences of a rigid motion
          constexpr double h = 1e-6;
          Pose6 plus = pose, minus = pose;
          plus(i) += h;
          minus(i) -= h;
          Eigen::Vector3d a, b;
          TransformPose6(plus.data(), in_board.data(), a.data());
          TransformPose6(minus.data(), in_board.data(), b.data());
          by_board.col(i) = (a - b) / (2 * h);
        }
        jbar.block(0, per + kPoseCount * static_cast<int>(k), 2, kPoseCount) =
            j.by_point * by_board / static_cast<double>(used.size());
      }
      if (!ok || used.empty()) continue;
      const Eigen::Matrix2d cov = jbar * sigma * jbar.transpose();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
      map.at<float>(r, q) = static_cast<float>(std::sqrt(std::max(0.0, eig.eigenvalues()(1))));
    }
  }
  return map;
}

Result<Eigen::Vector3d> TriangulatePixels(const std::vector<BaCamera>& cameras,
                                          const std::vector<int>& cams,
                                          const std::vector<Eigen::Vector2d>& pixels) {
  if (cams.size() < 2 || cams.size() != pixels.size())
    return FailedPrecondition("triangulation: needs 2 or more views");
  // Linear start: each view's ideal pixel x gives x cross (P X) = 0.
  Eigen::MatrixXd a(2 * cams.size(), 4);
  for (size_t k = 0; k < cams.size(); ++k) {
    const CameraModel m = CameraModelOf(cameras[static_cast<size_t>(cams[k])]);
    const Eigen::Vector2d x = m.UndistortPixel(pixels[k]);
    const Matrix34d P = m.ProjectionMatrix();
    a.row(2 * k) = x.x() * P.row(2) - P.row(0);
    a.row(2 * k + 1) = x.y() * P.row(2) - P.row(1);
  }
  const Eigen::Vector4d h =
      Eigen::JacobiSVD<Eigen::MatrixXd>(a, Eigen::ComputeFullV).matrixV().col(3);
  Eigen::Vector3d point = h.head<3>() / h(3);
  ceres::Problem problem;
  for (size_t k = 0; k < cams.size(); ++k)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PointResidual, 2, 3>(new PointResidual(
                                 cameras[static_cast<size_t>(cams[k])], pixels[k])),
                             nullptr, point.data());
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 20;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  return point;
}

}  // namespace cvbar
