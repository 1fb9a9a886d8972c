// The joint bundle adjustment of cameras and board poses (Ceres): parameter
// blocks, the corner reprojection cost, the robust solve, the covariance of
// the result and the fixed-camera RMS. Longer than 400 lines because the
// cost, the parameter packing and the covariance must agree on one layout;
// splitting them would put that layout in two places.
#include "calib/bundle_adjustment.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "calib/camera_calibration.h"

namespace cvbar {

Pose6 ToPose6(const Rigid3d& a_from_b) {
  Pose6 p;
  const Eigen::AngleAxisd aa(a_from_b.rotation);
  p.head<3>() = aa.axis() * aa.angle();
  p.tail<3>() = a_from_b.translation;
  return p;
}

Rigid3d FromPose6(const Pose6& p) {
  const Eigen::Vector3d w = p.head<3>();
  const double angle = w.norm();
  const Eigen::Quaterniond q = angle > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle))
                                         : Eigen::Quaterniond::Identity();
  return Rigid3d(q, p.tail<3>());
}

Intrinsics9 ToIntrinsics9(const Eigen::Matrix3d& K, const Vector5d& d) {
  Intrinsics9 p;
  p << K(0, 0), K(1, 1), K(0, 2), K(1, 2), d(0), d(1), d(2), d(3), d(4);
  return p;
}

Eigen::Matrix3d CameraMatrixOf(const Intrinsics9& p) {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = p(0);
  K(1, 1) = p(1);
  K(0, 2) = p(2);
  K(1, 2) = p(3);
  return K;
}

Vector5d DistortionOf(const Intrinsics9& p) { return p.tail<5>(); }

CameraModel CameraModelOf(const BaCamera& c) {
  CameraModel m;
  m.name = c.name;
  m.width = c.image_size.width;
  m.height = c.image_size.height;
  m.K = CameraMatrixOf(c.intrinsics);
  m.distortion = DistortionOf(c.intrinsics);
  m.camera_from_world = c.camera_from_rig;
  return m;
}

Eigen::Vector2d BaBoard::Normalised(int id) const {
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  for (const Eigen::Vector3d& c : corners) {
    lo = lo.cwiseMin(c.head<2>());
    hi = hi.cwiseMax(c.head<2>());
  }
  const Eigen::Vector2d extent = (hi - lo).cwiseMax(1e-12);
  return 2.0 * (corners[id].head<2>() - lo).cwiseQuotient(extent) - Eigen::Vector2d::Ones();
}

BaBoard BaBoard::Grid(int cols, int rows, double square_m) {
  BaBoard b;
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < cols; ++i) b.corners.emplace_back(i * square_m, j * square_m, 0.0);
  return b;
}

Status BaOptions::Check() const {
  if (!(loss_scale_px > 0)) return InvalidArgument("loss scale: must be > 0 px");
  if (!(outlier_sigmas >= 2)) return InvalidArgument("outlier sigmas: must be >= 2");
  if (!(outlier_floor_px >= 0)) return InvalidArgument("outlier floor: must be >= 0 px");
  if (max_rounds < 1 || max_rounds > 20) return InvalidArgument("rounds: must be in [1, 20]");
  if (max_iterations < 1) return InvalidArgument("iterations: must be >= 1");
  return OkStatus();
}

namespace {

// One corner: observed pixel minus the projection of the (warped) board point.
struct CornerCost {
  CornerCost(const Eigen::Vector2d& observed, const Eigen::Vector3d& flat, double u, double v)
      : observed(observed), flat(flat), bend_x(1 - u * u), bend_y(1 - v * v) {}

  template <typename T>
  bool operator()(const T* intrinsics, const T* camera_from_rig, const T* rig_from_board,
                  const T* warp, T* residual) const {
    const T in_board[3] = {T(flat.x()), T(flat.y()), warp[0] * bend_x + warp[1] * bend_y};
    T in_rig[3], in_camera[3], pixel[2];
    TransformPose6(rig_from_board, in_board, in_rig);
    TransformPose6(camera_from_rig, in_rig, in_camera);
    if (!ProjectPinhole9(intrinsics, in_camera, pixel)) return false;
    residual[0] = pixel[0] - T(observed.x());
    residual[1] = pixel[1] - T(observed.y());
    return true;
  }

  CornerCost(const BaBoard& board, int id, const Eigen::Vector2d& observed)
      : CornerCost(observed, board.corners[id], board.Normalised(id).x(),
                   board.Normalised(id).y()) {}

  static ceres::CostFunction* Create(const BaBoard& board, int id, const Eigen::Vector2d& px) {
    return new ceres::AutoDiffCostFunction<CornerCost, 2, kIntrinsicCount, kPoseCount, kPoseCount,
                                           2>(new CornerCost(board, id, px));
  }

  Eigen::Vector2d observed;
  Eigen::Vector3d flat;
  double bend_x, bend_y;
};

// The parameters Ceres works on, as plain arrays.
struct Parameters {
  std::vector<std::array<double, kIntrinsicCount>> intrinsics;
  std::vector<std::array<double, kPoseCount>> camera_from_rig;
  std::vector<std::array<double, kPoseCount>> rig_from_board;
  std::array<double, 2> warp{0, 0};

  Parameters(const std::vector<BaCamera>& cameras, const std::vector<Rigid3d>& boards) {
    for (const BaCamera& c : cameras) {
      std::array<double, kIntrinsicCount> in;
      std::array<double, kPoseCount> pose;
      Eigen::Map<Intrinsics9>(in.data()) = c.intrinsics;
      Eigen::Map<Pose6>(pose.data()) = ToPose6(c.camera_from_rig);
      intrinsics.push_back(in);
      camera_from_rig.push_back(pose);
    }
    for (const Rigid3d& b : boards) {
      std::array<double, kPoseCount> pose;
      Eigen::Map<Pose6>(pose.data()) = ToPose6(b);
      rig_from_board.push_back(pose);
    }
  }

  Eigen::Vector2d Residual(const BaBoard& board, const BaObservation& o, size_t i) const {
    const CornerCost cost(board, o.ids[i], o.pixels[i]);
    Eigen::Vector2d r;
    if (!cost(intrinsics[o.camera].data(), camera_from_rig[o.camera].data(),
              rig_from_board[o.view].data(), warp.data(), r.data()))
      r.setConstant(1e6);  // behind the camera: as bad as it gets
    return -r;             // observed - projected
  }
};

double RmsOf(const std::vector<std::vector<Eigen::Vector2d>>& residual,
             const std::vector<std::vector<bool>>& use, const std::vector<bool>& kept, int* n) {
  double sse = 0;
  *n = 0;
  for (size_t k = 0; k < residual.size(); ++k) {
    if (!kept[k]) continue;
    for (size_t i = 0; i < residual[k].size(); ++i) {
      if (!use[k][i]) continue;
      sse += residual[k][i].squaredNorm();
      ++*n;
    }
  }
  return *n > 0 ? std::sqrt(sse / (2.0 * *n)) : 0.0;
}

std::vector<std::vector<Eigen::Vector2d>> Residuals(const BaBoard& board, const Parameters& p,
                                                    const std::vector<BaObservation>& obs) {
  std::vector<std::vector<Eigen::Vector2d>> r(obs.size());
  for (size_t k = 0; k < obs.size(); ++k)
    for (size_t i = 0; i < obs[k].pixels.size(); ++i) r[k].push_back(p.Residual(board, obs[k], i));
  return r;
}

struct SolveSpec {
  bool robust = false;
  bool cameras_free = true;
  bool warp_free = false;
  int max_iterations = 200;
};

// Builds and solves one problem over the selected corners; returns the
// iterations used. `problem` (when given) keeps the problem for covariance.
int Solve(const BaBoard& board, const std::vector<BaObservation>& obs,
          const std::vector<bool>& kept, const std::vector<std::vector<bool>>& use,
          const SolveSpec& spec, double loss_scale, Parameters* p,
          std::unique_ptr<ceres::Problem>* keep_problem = nullptr) {
  auto problem = std::make_unique<ceres::Problem>();
  std::vector<bool> camera_used(p->intrinsics.size(), false), view_used(p->rig_from_board.size());
  for (size_t k = 0; k < obs.size(); ++k) {
    if (!kept[k]) continue;
    const BaObservation& o = obs[k];
    for (size_t i = 0; i < o.pixels.size(); ++i) {
      if (!use[k][i]) continue;
      ceres::LossFunction* loss = spec.robust ? new ceres::CauchyLoss(loss_scale) : nullptr;
      problem->AddResidualBlock(CornerCost::Create(board, o.ids[i], o.pixels[i]), loss,
                                p->intrinsics[o.camera].data(), p->camera_from_rig[o.camera].data(),
                                p->rig_from_board[o.view].data(), p->warp.data());
      camera_used[o.camera] = true;
      view_used[o.view] = true;
    }
  }
  for (size_t c = 0; c < camera_used.size(); ++c) {
    if (!camera_used[c]) continue;
    if (c == 0 || !spec.cameras_free)
      problem->SetParameterBlockConstant(p->camera_from_rig[c].data());
    if (!spec.cameras_free) problem->SetParameterBlockConstant(p->intrinsics[c].data());
  }
  if (!spec.warp_free) problem->SetParameterBlockConstant(p->warp.data());

  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_SCHUR;
  options.max_num_iterations = spec.max_iterations;
  options.function_tolerance = 1e-10;
  options.parameter_tolerance = 1e-10;
  options.num_threads = 2;
  ceres::Solver::Summary summary;
  ceres::Solve(options, problem.get(), &summary);
  if (keep_problem) *keep_problem = std::move(problem);
  return static_cast<int>(summary.iterations.size());
}

// sigma^2 (J^T J)^-1 over the camera and board blocks of the final problem.
Status Covariance(ceres::Problem* problem, Parameters* p, double sigma2, Eigen::MatrixXd* out) {
  const int n_cam = static_cast<int>(p->intrinsics.size());
  const int per = BaResult::CameraParameterCount();
  std::vector<const double*> blocks;
  std::vector<int> offsets, sizes;
  auto add = [&](const double* block, int offset, int size) {
    blocks.push_back(block);
    offsets.push_back(offset);
    sizes.push_back(size);
  };
  for (int c = 0; c < n_cam; ++c) {
    add(p->intrinsics[c].data(), c * per, kIntrinsicCount);
    if (c > 0) add(p->camera_from_rig[c].data(), c * per + kIntrinsicCount, kPoseCount);
  }
  for (size_t v = 0; v < p->rig_from_board.size(); ++v)
    if (problem->HasParameterBlock(p->rig_from_board[v].data()))
      add(p->rig_from_board[v].data(), n_cam * per + kPoseCount * static_cast<int>(v), kPoseCount);
  ceres::Covariance::Options options;
  options.algorithm_type = ceres::SPARSE_QR;
  options.num_threads = 2;
  ceres::Covariance covariance(options);
  if (!covariance.Compute(blocks, problem))
    return FailedPrecondition(
        "covariance: the problem is rank deficient (too few or too similar board views)");
  int total = 0;
  for (int s : sizes) total += s;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> joint(total, total);
  if (!covariance.GetCovarianceMatrix(blocks, joint.data()))
    return Internal("covariance: Ceres could not assemble the covariance");
  const int dim = n_cam * per + kPoseCount * static_cast<int>(p->rig_from_board.size());
  out->setZero(dim, dim);
  int ri = 0;
  for (size_t a = 0; a < blocks.size(); ++a) {
    int ci = 0;
    for (size_t b = 0; b < blocks.size(); ++b) {
      out->block(offsets[a], offsets[b], sizes[a], sizes[b]) =
          sigma2 * joint.block(ri, ci, sizes[a], sizes[b]);
      ci += sizes[b];
    }
    ri += sizes[a];
  }
  return OkStatus();
}

Status CheckObservations(const BaBoard& board, size_t cameras, size_t views,
                         const std::vector<BaObservation>& obs) {
  const int corners = static_cast<int>(board.corners.size());
  for (const BaObservation& o : obs) {
    if (o.camera < 0 || static_cast<size_t>(o.camera) >= cameras)
      return InvalidArgument(o.name + ": camera " + std::to_string(o.camera) + " out of range");
    if (o.view < 0 || static_cast<size_t>(o.view) >= views)
      return InvalidArgument(o.name + ": view " + std::to_string(o.view) + " out of range");
    if (o.ids.size() != o.pixels.size())
      return InvalidArgument(o.name + ": corner ids and pixels differ in count");
    for (int id : o.ids)
      if (id < 0 || id >= corners)
        return InvalidArgument(o.name + ": corner id " + std::to_string(id) + " out of range");
  }
  return OkStatus();
}

}  // namespace

Result<BaResult> BundleAdjust(const BaBoard& board, std::vector<BaCamera> cameras,
                              std::vector<Rigid3d> rig_from_board,
                              const std::vector<BaObservation>& obs, const BaOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CVBAR_RETURN_IF_ERROR(CheckObservations(board, cameras.size(), rig_from_board.size(), obs));
  const auto start = std::chrono::steady_clock::now();
  const Parameters initial(cameras, rig_from_board);
  Parameters p = initial;

  BaResult r;
  r.observation_kept.assign(obs.size(), true);
  r.inlier.resize(obs.size());
  for (size_t k = 0; k < obs.size(); ++k) r.inlier[k].assign(obs[k].pixels.size(), true);

  auto check_cameras = [&]() -> Status {
    std::vector<int> count(cameras.size(), 0);
    for (size_t k = 0; k < obs.size(); ++k)
      if (r.observation_kept[k]) ++count[obs[k].camera];
    for (size_t c = 0; c < cameras.size(); ++c)
      if (count[c] < 3)
        return FailedPrecondition(cameras[c].name + ": " + std::to_string(count[c]) +
                                  " board views kept, need 3");
    return OkStatus();
  };
  CVBAR_RETURN_IF_ERROR(check_cameras());

  SolveSpec robust{
      .robust = true, .warp_free = options.estimate_warp, .max_iterations = options.max_iterations};
  for (r.rounds = 1; r.rounds <= options.max_rounds; ++r.rounds) {
    r.iterations +=
        Solve(board, obs, r.observation_kept, r.inlier, robust, options.loss_scale_px, &p);
    const auto res = Residuals(board, p, obs);
    // Robust sigma per coordinate from the inliers' median absolute residual.
    std::vector<double> abs_components;
    for (size_t k = 0; k < obs.size(); ++k)
      for (size_t i = 0; i < res[k].size(); ++i)
        if (r.observation_kept[k] && r.inlier[k][i]) {
          abs_components.push_back(std::abs(res[k][i].x()));
          abs_components.push_back(std::abs(res[k][i].y()));
        }
    const double sigma = abs_components.empty() ? 0 : 1.4826 * Median(abs_components);
    const double limit = std::max(options.outlier_floor_px, options.outlier_sigmas * sigma);
    bool changed = false;
    std::vector<double> obs_rms;
    std::vector<double> rms(obs.size(), 0);
    for (size_t k = 0; k < obs.size(); ++k) {
      if (!r.observation_kept[k]) continue;
      int out = 0, in = 0;
      double sse = 0;
      for (size_t i = 0; i < res[k].size(); ++i) {
        if (!r.inlier[k][i]) {
          ++out;
          continue;
        }
        if (res[k][i].norm() > limit) {
          r.inlier[k][i] = false;
          changed = true;
          ++out;
        } else {
          sse += res[k][i].squaredNorm();
          ++in;
        }
      }
      rms[k] = in > 0 ? std::sqrt(sse / (2.0 * in)) : 1e9;
      char why[96];
      if (4 * out > static_cast<int>(res[k].size())) {
        std::snprintf(why, sizeof why, "%d of %zu corners are outliers (> %.2f px)", out,
                      res[k].size(), limit);
        r.rejected.push_back(obs[k].name + ": " + why);
        r.observation_kept[k] = false;
        changed = true;
      } else {
        obs_rms.push_back(rms[k]);
      }
    }
    if (!obs_rms.empty()) {
      const double view_limit = std::max(options.outlier_floor_px, 3 * Median(obs_rms));
      for (size_t k = 0; k < obs.size(); ++k) {
        if (!r.observation_kept[k] || rms[k] <= view_limit) continue;
        char why[96];
        std::snprintf(why, sizeof why, "view RMS %.2f px > %.2f px", rms[k], view_limit);
        r.rejected.push_back(obs[k].name + ": " + why);
        r.observation_kept[k] = false;
        changed = true;
      }
    }
    CVBAR_RETURN_IF_ERROR(check_cameras());
    if (!changed) break;
  }
  r.rounds = std::min(r.rounds, options.max_rounds);

  // Final plain least squares on the inliers.
  SolveSpec plain = robust;
  plain.robust = false;
  std::unique_ptr<ceres::Problem> problem;
  r.iterations +=
      Solve(board, obs, r.observation_kept, r.inlier, plain, options.loss_scale_px, &p, &problem);
  r.residual = Residuals(board, p, obs);
  r.rms_after_px = RmsOf(r.residual, r.inlier, r.observation_kept, &r.corners_used);
  int n_before = 0;
  r.rms_before_px = RmsOf(Residuals(board, initial, obs), r.inlier, r.observation_kept, &n_before);
  r.observation_rms.assign(obs.size(), 0);
  r.view_used.assign(rig_from_board.size(), false);
  for (size_t k = 0; k < obs.size(); ++k)
    if (r.observation_kept[k]) r.view_used[obs[k].view] = true;
  for (size_t k = 0; k < obs.size(); ++k) {
    if (!r.observation_kept[k]) continue;
    double sse = 0;
    int n = 0;
    for (size_t i = 0; i < r.residual[k].size(); ++i) {
      if (!r.inlier[k][i]) {
        ++r.corners_rejected;
        continue;
      }
      sse += r.residual[k][i].squaredNorm();
      ++n;
    }
    r.observation_rms[k] = n > 0 ? std::sqrt(sse / (2.0 * n)) : 0;
  }
  const int m = 2 * r.corners_used;
  const int n_params = problem->NumParameters() - [&] {
    int constant = 0;
    std::vector<double*> blocks;
    problem->GetParameterBlocks(&blocks);
    for (double* b : blocks)
      if (problem->IsParameterBlockConstant(b)) constant += problem->ParameterBlockSize(b);
    return constant;
  }();
  if (m <= n_params)
    return FailedPrecondition("too few corners: " + std::to_string(r.corners_used) + " for " +
                              std::to_string(n_params) + " unknowns");
  r.sigma_px = std::sqrt(2.0 * r.corners_used * r.rms_after_px * r.rms_after_px / (m - n_params));
  if (options.covariance)
    CVBAR_RETURN_IF_ERROR(Covariance(problem.get(), &p, r.sigma_px * r.sigma_px, &r.covariance));

  for (size_t c = 0; c < cameras.size(); ++c) {
    cameras[c].intrinsics = Eigen::Map<const Intrinsics9>(p.intrinsics[c].data());
    cameras[c].camera_from_rig = FromPose6(Eigen::Map<const Pose6>(p.camera_from_rig[c].data()));
  }
  for (size_t v = 0; v < rig_from_board.size(); ++v)
    rig_from_board[v] = FromPose6(Eigen::Map<const Pose6>(p.rig_from_board[v].data()));
  r.cameras = std::move(cameras);
  r.rig_from_board = std::move(rig_from_board);
  r.warp = {p.warp[0], p.warp[1]};
  r.solve_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

double RmsWithCamerasFixed(const BaBoard& board, const std::vector<BaCamera>& cameras,
                           std::vector<Rigid3d> rig_from_board,
                           const std::vector<BaObservation>& obs,
                           const std::vector<std::vector<bool>>& use_in) {
  std::vector<std::vector<bool>> use = use_in;
  if (use.empty()) {
    use.resize(obs.size());
    for (size_t k = 0; k < obs.size(); ++k) use[k].assign(obs[k].pixels.size(), true);
  }
  Parameters p(cameras, rig_from_board);
  const std::vector<bool> kept(obs.size(), true);
  Solve(board, obs, kept, use, SolveSpec{.cameras_free = false}, 1.0, &p);
  int n = 0;
  return RmsOf(Residuals(board, p, obs), use, kept, &n);
}

}  // namespace cvbar
