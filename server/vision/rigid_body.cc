#include "server/vision/rigid_body.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

namespace cvbar {

namespace {

// Two fits of one body differ in pose when their rotations differ by more
// than this (radians) or their origins by more than the distance tolerance.
constexpr double kDifferentRotationRad = 0.05;

std::string Metres(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.4g m", v);
  return buf;
}

}  // namespace

namespace {

Rigid3d Kabsch(const Eigen::Vector3d* body, const Eigen::Vector3d* world, int count) {
  const double n = static_cast<double>(count);
  Eigen::Vector3d cb = Eigen::Vector3d::Zero(), cw = Eigen::Vector3d::Zero();
  for (int i = 0; i < count; ++i) {
    cb += body[i];
    cw += world[i];
  }
  cb /= n;
  cw /= n;
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (int i = 0; i < count; ++i) H.noalias() += (body[i] - cb) * (world[i] - cw).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (V * U.transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R = V * D * U.transpose();
  return Rigid3d::FromMatrix(R, cw - R * cb);
}

double Spread(const Eigen::Vector3d* points, int count) {
  if (count < 2) return 0.0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i = 0; i < count; ++i) c += points[i];
  c /= static_cast<double>(count);
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (int i = 0; i < count; ++i) C.noalias() += (points[i] - c) * (points[i] - c).transpose();
  C /= static_cast<double>(count);
  // Eigenvalues ascending: the two smaller ones are the spread off the line.
  const Eigen::Vector3d ev =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(C, Eigen::EigenvaluesOnly).eigenvalues();
  return std::sqrt(std::max(0.0, ev[0] + ev[1]));
}

}  // namespace

Rigid3d KabschFit(const std::vector<Eigen::Vector3d>& body,
                  const std::vector<Eigen::Vector3d>& world) {
  CVBAR_CHECK(body.size() == world.size() && body.size() >= 3);
  return Kabsch(body.data(), world.data(), static_cast<int>(body.size()));
}

double OffAxisSpread(const std::vector<Eigen::Vector3d>& points) {
  return Spread(points.data(), static_cast<int>(points.size()));
}

Status RigidBodyOptions::Check() const {
  if (!(max_rms_m > 0)) return InvalidArgument("rigid_body.max_rms_m: must be > 0");
  if (!(distance_tolerance_m > 0)) {
    return InvalidArgument("rigid_body.distance_tolerance_m: must be > 0");
  }
  if (max_missing < 0) return InvalidArgument("rigid_body.max_missing: must be >= 0");
  if (!(min_off_axis_m > 0)) return InvalidArgument("rigid_body.min_off_axis_m: must be > 0");
  return OkStatus();
}

Result<RigidBodyFitter> RigidBodyFitter::Create(RigidBodyModel model,
                                                const RigidBodyOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  const std::string where = "rigid body '" + model.name + "'";
  const int n = static_cast<int>(model.markers.size());
  if (n < 3 || n > kMaxMarkers) {
    return InvalidArgument(where + ": markers: need 3 to " + std::to_string(kMaxMarkers) +
                           ", got " + std::to_string(n));
  }
  std::vector<Eigen::Vector3d> body;
  for (int i = 0; i < n; ++i) {
    if (model.markers[i].colour < 0) {
      return InvalidArgument(where + ": markers[" + std::to_string(i) + "].colour: must be >= 0");
    }
    body.push_back(model.markers[i].position_in_body);
  }
  RigidBodyFitter f;
  f.distance_.assign(n * n, 0.0);
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) {
      f.distance_[a * n + b] = (body[a] - body[b]).norm();
      if (a < b && f.distance_[a * n + b] < options.distance_tolerance_m) {
        return InvalidArgument(where + ": markers[" + std::to_string(a) + "] and markers[" +
                               std::to_string(b) +
                               "] are closer than rigid_body.distance_tolerance_m");
      }
    }
  }
  const double spread = OffAxisSpread(body);
  if (spread < options.min_off_axis_m) {
    return InvalidArgument(where + ": markers are collinear (off-axis spread " + Metres(spread) +
                           " < rigid_body.min_off_axis_m " + Metres(options.min_off_axis_m) + ")");
  }
  f.model_ = std::move(model);
  f.options_ = options;
  // Which subsets of markers are degenerate depends on the model only:
  // tabulate it for bodies small enough (2^12 subsets).
  if (n <= 12) {
    f.spread_ok_.assign(size_t{1} << n, 0);
    std::array<Eigen::Vector3d, kMaxMarkers> pts;
    for (uint32_t mask = 0; mask < (uint32_t{1} << n); ++mask) {
      int count = 0;
      for (int m = 0; m < n; ++m)
        if (mask >> m & 1) pts[count++] = body[m];
      f.spread_ok_[mask] = count >= 3 && Spread(pts.data(), count) >= options.min_off_axis_m;
    }
  }
  return f;
}

bool RigidBodyFitter::Degenerate(uint32_t mask) const {
  if (!spread_ok_.empty()) return !spread_ok_[mask];
  std::array<Eigen::Vector3d, kMaxMarkers> body;
  int count = 0;
  for (size_t m = 0; m < model_.markers.size(); ++m)
    if (mask >> m & 1) body[count++] = model_.markers[m].position_in_body;
  return Spread(body.data(), count) < options_.min_off_axis_m;
}

Result<RigidBodyFit> RigidBodyFitter::Fit(const std::vector<MarkerCandidate>& candidates) const {
  const int n = static_cast<int>(model_.markers.size());
  const int nc = static_cast<int>(candidates.size());
  const int min_used = std::max(3, n - options_.max_missing);
  const double tol = options_.distance_tolerance_m;

  // Depth-first search over assignments consistent with the distance
  // signature; each complete one (>= min_used markers) is kept.
  struct Found {
    std::array<int, kMaxMarkers> assign;
    uint32_t mask;
    int count;
  };
  std::vector<Found> found;
  std::array<int, kMaxMarkers> assign;
  assign.fill(-1);
  std::vector<char> taken(nc, 0);
  int best_partial = 0;
  auto consistent = [&](int m, int k) {
    for (int m2 = 0; m2 < m; ++m2) {
      if (assign[m2] < 0) continue;
      const double d =
          (candidates[k].point_in_world - candidates[assign[m2]].point_in_world).norm();
      if (std::abs(d - distance_[m * n + m2]) > tol) return false;
    }
    return true;
  };
  auto search = [&](auto&& self, int m, int used, uint32_t mask) -> void {
    best_partial = std::max(best_partial, used);
    if (used + (n - m) < min_used) return;
    if (m == n) {
      found.push_back({assign, mask, used});
      return;
    }
    const int colour = model_.markers[m].colour;
    for (int k = 0; k < nc; ++k) {
      if (candidates[k].marker != colour || taken[k] || !consistent(m, k)) continue;
      assign[m] = k;
      taken[k] = 1;
      self(self, m + 1, used + 1, mask | (uint32_t{1} << m));
      taken[k] = 0;
      assign[m] = -1;
    }
    self(self, m + 1, used, mask);  // body marker m missing
  };
  search(search, 0, 0, 0);
  auto where = [&] { return "rigid body '" + model_.name + "'"; };
  if (found.empty()) {
    return Status(StatusCode::kNotFound,
                  where() + ": " + std::to_string(best_partial) + " of " + std::to_string(n) +
                      " markers found consistent with its shape; need " + std::to_string(min_used));
  }
  std::stable_sort(found.begin(), found.end(),
                   [](const Found& a, const Found& b) { return a.count > b.count; });

  // Evaluate level by level (most markers first); the first level with an
  // accepted fit wins.
  struct Evaluated {
    const Found* found;
    Rigid3d pose;
    double rms;
  };
  std::vector<Evaluated> accepted;
  std::array<Eigen::Vector3d, kMaxMarkers> body, world;
  bool saw_collinear = false;
  double best_rejected_rms = std::numeric_limits<double>::infinity();
  for (size_t start = 0; start < found.size();) {
    const int level = found[start].count;
    size_t end = start;
    while (end < found.size() && found[end].count == level) ++end;
    accepted.clear();
    for (size_t i = start; i < end; ++i) {
      if (Degenerate(found[i].mask)) {
        saw_collinear = true;
        continue;
      }
      int count = 0;
      for (int m = 0; m < n; ++m) {
        if (found[i].assign[m] < 0) continue;
        body[count] = model_.markers[m].position_in_body;
        world[count++] = candidates[found[i].assign[m]].point_in_world;
      }
      const Rigid3d T = Kabsch(body.data(), world.data(), count);
      const Eigen::Matrix3d R = T.RotationMatrix();
      double sse = 0;
      for (int j = 0; j < count; ++j) sse += (R * body[j] + T.translation - world[j]).squaredNorm();
      const double rms = std::sqrt(sse / count);
      if (rms <= options_.max_rms_m) {
        accepted.push_back({&found[i], T, rms});
      } else {
        best_rejected_rms = std::min(best_rejected_rms, rms);
      }
    }
    if (!accepted.empty()) {
      const auto best =
          std::min_element(accepted.begin(), accepted.end(),
                           [](const Evaluated& a, const Evaluated& b) { return a.rms < b.rms; });
      RigidBodyFit fit;
      fit.world_from_body = best->pose;
      fit.rms_m = best->rms;
      fit.markers_used = level;
      fit.candidate_of_marker.assign(best->found->assign.begin(), best->found->assign.begin() + n);
      for (const auto& other : accepted) {
        if (&other == &*best) continue;
        const double angle = other.pose.rotation.angularDistance(best->pose.rotation);
        fit.ambiguous |= angle > kDifferentRotationRad ||
                         (other.pose.translation - best->pose.translation).norm() > tol;
      }
      return fit;
    }
    start = end;
  }
  if (std::isfinite(best_rejected_rms)) {
    return OutOfRange(where() + ": fit RMS " + Metres(best_rejected_rms) +
                      " above rigid_body.max_rms_m " + Metres(options_.max_rms_m));
  }
  CVBAR_CHECK(saw_collinear);
  return FailedPrecondition(where() + ": the markers found are collinear (off-axis spread below " +
                            "rigid_body.min_off_axis_m " + Metres(options_.min_off_axis_m) +
                            "); orientation undetermined");
}

}  // namespace cvbar
