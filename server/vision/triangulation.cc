#include "server/vision/triangulation.h"

#include <Eigen/Cholesky>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

namespace cvbar {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxViews = 64;  // views are tracked in a 64-bit mask

using Mask = uint64_t;

// Reprojection error in pixels; +inf when X is closer than min_depth.
double ViewError(const Matrix34d& P, const Eigen::Vector2d& px, const Eigen::Vector3d& X,
                 double min_depth) {
  const Eigen::Vector3d p = P.leftCols<3>() * X + P.col(3);
  if (!(p.z() >= min_depth)) return kInf;
  return std::hypot(p.x() / p.z() - px.x(), p.y() / p.z() - px.y());
}

// Normalised DLT over the views in mask: the unit 4-vector X minimising
// |A X|, i.e. the right singular vector of A for its smallest singular value.
// It is computed as the smallest eigenvector of the 4x4 normal matrix
// N = A^T A by inverse iteration, started from the inhomogeneous solution
// (X_w = 1). The gap to the next singular value is wide for any usable
// baseline, so two or three steps reach round-off: the same vector as
// Eigen::JacobiSVD (the tests compare them) at about a tenth of its cost,
// which matters at one call per marker per frame. Sets *degenerate when the
// solution is at infinity (parallel rays) or not finite.
Eigen::Vector3d DltMasked(const Matrix34d* P, const Eigen::Vector2d* px, int n, Mask mask,
                          bool* degenerate) {
  Eigen::Matrix4d N = Eigen::Matrix4d::Zero();
  for (int i = 0; i < n; ++i) {
    if (!(mask >> i & 1)) continue;
    for (int k = 0; k < 2; ++k) {
      const Eigen::RowVector4d row = px[i][k] * P[i].row(2) - P[i].row(k);
      const double norm2 = row.squaredNorm();
      if (norm2 > 0) N.noalias() += row.transpose() * row / norm2;
    }
  }
  Eigen::Vector4d X;
  X.head<3>() = N.topLeftCorner<3, 3>().ldlt().solve(-N.topRightCorner<3, 1>());
  X[3] = 1.0;
  if (!X.allFinite()) X = Eigen::Vector4d::UnitW();
  X.normalize();
  // A tiny shift keeps the (possibly exactly singular) N invertible.
  Eigen::Matrix4d shifted = N;
  shifted.diagonal().array() += 1e-12 * N.trace();
  const Eigen::LDLT<Eigen::Matrix4d> ldlt(shifted);
  for (int it = 0; it < 10; ++it) {
    Eigen::Vector4d Y = ldlt.solve(X);
    Y.normalize();
    if (Y.dot(X) < 0) Y = -Y;
    const double change = (Y - X).squaredNorm();
    X = Y;
    if (!(change > 1e-30)) break;
  }
  *degenerate = !(std::abs(X[3]) > 1e-12) || !X.allFinite();
  if (*degenerate) return Eigen::Vector3d::Zero();
  return X.head<3>() / X[3];
}

// Levenberg-Marquardt on the summed squared reprojection error of the views
// in mask. Returns the refined point (X itself if no step improved it).
Eigen::Vector3d RefineMasked(const Matrix34d* P, const Eigen::Vector2d* px, int n, Mask mask,
                             Eigen::Vector3d X, int max_iterations) {
  auto cost = [&](const Eigen::Vector3d& Y) {
    double c = 0;
    for (int i = 0; i < n; ++i) {
      if (!(mask >> i & 1)) continue;
      const Eigen::Vector3d p = P[i].leftCols<3>() * Y + P[i].col(3);
      if (!(p.z() > 0)) return kInf;
      const double du = p.x() / p.z() - px[i].x(), dv = p.y() / p.z() - px[i].y();
      c += du * du + dv * dv;
    }
    return c;
  };
  double c = cost(X);
  if (!std::isfinite(c)) return X;
  double lambda = 1e-4;
  for (int it = 0; it < max_iterations; ++it) {
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i) {
      if (!(mask >> i & 1)) continue;
      const Eigen::Vector3d p = P[i].leftCols<3>() * X + P[i].col(3);
      const double iz = 1.0 / p.z();
      const double u = p.x() * iz, v = p.y() * iz;
      Eigen::Matrix<double, 2, 3> J;
      J.row(0) = (P[i].row(0).head<3>() - u * P[i].row(2).head<3>()) * iz;
      J.row(1) = (P[i].row(1).head<3>() - v * P[i].row(2).head<3>()) * iz;
      const Eigen::Vector2d res(u - px[i].x(), v - px[i].y());
      H.noalias() += J.transpose() * J;
      g.noalias() += J.transpose() * res;
    }
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::Matrix3d Hd = H;
      Hd.diagonal() *= 1.0 + lambda;
      const Eigen::Vector3d step = -Hd.ldlt().solve(g);
      const Eigen::Vector3d Y = X + step;
      const double cy = cost(Y);
      if (cy <= c) {
        const double gain = c - cy;
        X = Y;
        c = cy;
        lambda = std::max(lambda * 0.1, 1e-12);
        improved = true;
        // Converged: the step is far below a micrometre or the cost no
        // longer moves.
        if (step.squaredNorm() < 1e-18 || gain <= 1e-14 * (c + 1e-30)) return X;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  return X;
}

}  // namespace

Status TriangulationOptions::Check() const {
  if (!(max_reprojection_px > 0)) {
    return InvalidArgument("triangulation.max_reprojection_px: must be > 0");
  }
  if (!(min_depth_m >= 0)) return InvalidArgument("triangulation.min_depth_m: must be >= 0");
  if (max_iterations < 0) return InvalidArgument("triangulation.max_iterations: must be >= 0");
  return OkStatus();
}

const char* TriangulationFailureName(TriangulationFailure failure) {
  switch (failure) {
    case TriangulationFailure::kNone:
      return "ok";
    case TriangulationFailure::kTooFewViews:
      return "too few consistent views";
    case TriangulationFailure::kDegenerate:
      return "degenerate geometry (parallel rays)";
    case TriangulationFailure::kBehindCamera:
      return "point behind a camera";
    case TriangulationFailure::kReprojectionError:
      return "reprojection error above the threshold";
  }
  return "unknown";
}

Eigen::Vector3d TriangulateDlt(const std::vector<Matrix34d>& P,
                               const std::vector<Eigen::Vector2d>& px) {
  CVBAR_CHECK(P.size() == px.size());
  CVBAR_CHECK(P.size() >= 2 && P.size() <= kMaxViews);
  const int n = static_cast<int>(P.size());
  const Mask all = n == 64 ? ~Mask{0} : (Mask{1} << n) - 1;
  bool degenerate = false;
  return DltMasked(P.data(), px.data(), n, all, &degenerate);
}

Triangulation Triangulate(const std::vector<Matrix34d>& P, const std::vector<Eigen::Vector2d>& px,
                          const TriangulationOptions& options) {
  CVBAR_CHECK(P.size() == px.size());
  CVBAR_CHECK(P.size() <= kMaxViews);
  const int n = static_cast<int>(P.size());
  Triangulation out;
  out.per_view_error_px.assign(n, kInf);
  out.view_used.assign(n, false);
  if (n < 2) {
    out.failure = TriangulationFailure::kTooFewViews;
    return out;
  }
  const double thr = options.max_reprojection_px;
  const double min_depth = options.min_depth_m;
  const Matrix34d* Pd = P.data();
  const Eigen::Vector2d* xd = px.data();
  const Mask all = n == 64 ? ~Mask{0} : (Mask{1} << n) - 1;

  // Solves on a mask, fills per-view errors, returns false when degenerate.
  Eigen::Vector3d X;
  auto solve = [&](Mask mask) {
    bool degenerate = false;
    X = DltMasked(Pd, xd, n, mask, &degenerate);
    if (degenerate) return false;
    if (options.max_iterations > 0) X = RefineMasked(Pd, xd, n, mask, X, options.max_iterations);
    for (int i = 0; i < n; ++i) out.per_view_error_px[i] = ViewError(Pd[i], xd[i], X, min_depth);
    return true;
  };
  auto inliers = [&]() {
    Mask m = 0;
    for (int i = 0; i < n; ++i)
      if (out.per_view_error_px[i] <= thr) m |= Mask{1} << i;
    return m;
  };

  Mask used = all;
  const bool all_solved = solve(used);
  if (!all_solved && n < 3) {
    out.failure = TriangulationFailure::kDegenerate;
    return out;
  }
  if (n >= 3 && (!all_solved || inliers() != all)) {
    // Some view disagrees: the pair of views that explains the most views
    // (then the smallest squared error over them) defines the inliers.
    int best_count = 0;
    double best_sse = kInf;
    Mask best = 0;
    for (int i = 0; i < n; ++i) {
      for (int j = i + 1; j < n; ++j) {
        bool degenerate = false;
        const Mask pair = (Mask{1} << i) | (Mask{1} << j);
        const Eigen::Vector3d Y = DltMasked(Pd, xd, n, pair, &degenerate);
        if (degenerate) continue;
        int count = 0;
        double sse = 0;
        Mask m = 0;
        for (int k = 0; k < n; ++k) {
          const double e = ViewError(Pd[k], xd[k], Y, min_depth);
          if (e <= thr) {
            ++count;
            sse += e * e;
            m |= Mask{1} << k;
          }
        }
        if ((m & pair) != pair) continue;
        if (count > best_count || (count == best_count && sse < best_sse)) {
          best_count = count;
          best_sse = sse;
          best = m;
        }
      }
    }
    if (best_count < 2) {
      out.failure = TriangulationFailure::kTooFewViews;
      return out;
    }
    used = best;
    if (!solve(used)) {
      out.failure = TriangulationFailure::kDegenerate;
      return out;
    }
    // One more pass: the refined point may admit (or drop) a view.
    const Mask again = inliers();
    if (again != used && std::popcount(again) >= 2) {
      used = again;
      if (!solve(used)) {
        out.failure = TriangulationFailure::kDegenerate;
        return out;
      }
    }
  }

  double sse = 0;
  bool behind = false, too_far = false;
  for (int i = 0; i < n; ++i) {
    if (!(used >> i & 1)) continue;
    const double e = out.per_view_error_px[i];
    behind |= std::isinf(e);
    too_far |= e > thr;
    sse += e * e;
  }
  out.views_used = std::popcount(used);
  for (int i = 0; i < n; ++i) out.view_used[i] = used >> i & 1;
  out.point_in_world = X;
  out.rms_reprojection_px = std::sqrt(sse / out.views_used);
  if (behind) {
    out.failure = TriangulationFailure::kBehindCamera;
  } else if (too_far) {
    out.failure = TriangulationFailure::kReprojectionError;
  } else {
    out.ok = true;
  }
  return out;
}

}  // namespace cvbar
