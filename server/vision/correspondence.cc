// Epipolar correspondence across the rig's cameras: the gated assignment
// (Hungarian method), the per-colour matching of blobs between camera pairs
// and the triangulated candidates. Longer than 400 lines because the
// matcher's stages share its per-frame scratch state and the hot loop; they
// are one algorithm, read top to bottom.
#include "server/vision/correspondence.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace cvbar {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Assignment costs: a forbidden (gated-out) pair is never worth taking, and
// leaving a blob unmatched costs more than any sum of allowed pairs, so the
// assignment first maximises the number of pairs, then minimises their cost.
constexpr double kForbidden = 1e9;
constexpr double kUnmatched = 1e6;

// Minimum-cost perfect assignment of a square n x n matrix (row-major), the
// Kuhn-Munkres algorithm with potentials, O(n^3). Deterministic: ties go to
// the lower column index.
void Hungarian(const std::vector<double>& a, int n, std::vector<int>* row_to_col) {
  std::vector<double> u(n + 1, 0.0), v(n + 1, 0.0), minv(n + 1);
  std::vector<int> p(n + 1, 0), way(n + 1, 0);
  std::vector<char> done(n + 1);
  for (int i = 1; i <= n; ++i) {
    p[0] = i;
    int j0 = 0;
    std::fill(minv.begin(), minv.end(), kInf);
    std::fill(done.begin(), done.end(), 0);
    do {
      done[j0] = 1;
      const int i0 = p[j0];
      double delta = kInf;
      int j1 = 0;
      for (int j = 1; j <= n; ++j) {
        if (done[j]) continue;
        const double cur = a[(i0 - 1) * n + (j - 1)] - u[i0] - v[j];
        if (cur < minv[j]) {
          minv[j] = cur;
          way[j] = j0;
        }
        if (minv[j] < delta) {
          delta = minv[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= n; ++j) {
        if (done[j]) {
          u[p[j]] += delta;
          v[j] -= delta;
        } else {
          minv[j] -= delta;
        }
      }
      j0 = j1;
    } while (p[j0] != 0);
    do {
      const int j1 = way[j0];
      p[j0] = p[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  row_to_col->assign(n, -1);
  for (int j = 1; j <= n; ++j)
    if (p[j] != 0) (*row_to_col)[p[j] - 1] = j - 1;
}

// Minimum-cost matching of n rows and m columns where only pairs with
// cost <= gate may match: the largest number of pairs (at most max_pairs),
// then the least total cost. Returns (row, col) pairs, rows ascending.
std::vector<std::pair<int, int>> GatedAssignment(const std::vector<double>& cost, int n, int m,
                                                 double gate, int max_pairs) {
  std::vector<std::pair<int, int>> pairs;
  if (n == 0 || m == 0 || max_pairs <= 0) return pairs;
  auto real = [&](int i, int j) { return cost[i * m + j] <= gate ? cost[i * m + j] : kForbidden; };
  std::vector<int> assign;
  // Uncapped: every blob may stay unmatched at kUnmatched.
  const int s = n + m;
  std::vector<double> a(s * s, 0.0);
  for (int i = 0; i < s; ++i)
    for (int j = 0; j < s; ++j)
      a[i * s + j] = (i < n && j < m) ? real(i, j) : (i < n || j < m) ? kUnmatched : 0.0;
  Hungarian(a, s, &assign);
  for (int i = 0; i < n; ++i)
    if (assign[i] < m && cost[i * m + assign[i]] <= gate) pairs.emplace_back(i, assign[i]);
  if (static_cast<int>(pairs.size()) <= max_pairs) return pairs;
  // Capped at k pairs: n + m - k rows and columns, dummies match real blobs
  // for free and never each other, so exactly k real pairs form.
  const int k = max_pairs;
  const int sk = n + m - k;
  a.assign(sk * sk, 0.0);
  for (int i = 0; i < sk; ++i)
    for (int j = 0; j < sk; ++j)
      a[i * sk + j] = (i < n && j < m) ? real(i, j) : (i >= n && j >= m) ? kForbidden : 0.0;
  Hungarian(a, sk, &assign);
  pairs.clear();
  for (int i = 0; i < n; ++i)
    if (assign[i] < m && cost[i * m + assign[i]] <= gate) pairs.emplace_back(i, assign[i]);
  return pairs;
}

double LineDistance(const Eigen::Vector3d& line, const Eigen::Vector2d& x) {
  const double n = std::hypot(line.x(), line.y());
  if (!(n > 0)) return kInf;
  return std::abs(line.x() * x.x() + line.y() * x.y() + line.z()) / n;
}

// The point nearest (least squares, perpendicular distance) to rays from
// centres C[i] along unit directions d[i]: sum (I - d d^T) X = sum (I - d d^T) C.
// Cheap enough to seed every candidate track; the tracker refines matched
// markers with Triangulate(). False for (near) parallel rays.
bool RayPoint(const Eigen::Vector3d* const* C, const Eigen::Vector3d* const* d, int n,
              Eigen::Vector3d* X) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Matrix3d Ai = Eigen::Matrix3d::Identity() - *d[i] * d[i]->transpose();
    A += Ai;
    b.noalias() += Ai * *C[i];
  }
  const double det = A.determinant();
  if (!(std::abs(det) > 1e-12)) return false;
  *X = A.inverse() * b;
  return X->allFinite();
}

// Ideal pixel of X; false when X is not in front of the camera.
bool ProjectIdeal(const Matrix34d& P, const Eigen::Vector3d& X, Eigen::Vector2d* px) {
  const Eigen::Vector3d p = P.leftCols<3>() * X + P.col(3);
  if (!(p.z() > 0)) return false;
  *px = p.head<2>() / p.z();
  return true;
}

constexpr int kMaxCameras = CorrespondenceMatcher::kMaxCameras;

// A multi-view track: blob (input index) per camera or -1.
struct Track {
  std::array<int, kMaxCameras> blob;
  int views = 0;
  double rms_px = 0.0;
};

}  // namespace

// Blobs of one colour class: order[begin[k] .. end[k]) are camera k's blobs
// (input indices), sorted by pixel position.
struct CorrespondenceMatcher::ColourRun {
  int marker = 0;
  const int* order = nullptr;
  std::array<int, kMaxCameras> begin{};
  std::array<int, kMaxCameras> end{};
};

double SymmetricEpipolarDistance(const Eigen::Matrix3d& F_ab, const Eigen::Vector2d& x_a,
                                 const Eigen::Vector2d& x_b) {
  const Eigen::Vector3d line_in_b = F_ab * x_a.homogeneous();
  const Eigen::Vector3d line_in_a = F_ab.transpose() * x_b.homogeneous();
  return 0.5 * (LineDistance(line_in_b, x_b) + LineDistance(line_in_a, x_a));
}

Status CorrespondenceOptions::Check() const {
  if (!(max_epipolar_px > 0)) return InvalidArgument("correspondence.max_epipolar_px: must be > 0");
  if (!(max_reprojection_px > 0)) {
    return InvalidArgument("correspondence.max_reprojection_px: must be > 0");
  }
  if (!(ambiguity_margin_px >= 0)) {
    return InvalidArgument("correspondence.ambiguity_margin_px: must be >= 0");
  }
  return OkStatus();
}

Result<CorrespondenceMatcher> CorrespondenceMatcher::Create(const Rig& rig,
                                                            std::vector<int> expected_per_marker,
                                                            const CorrespondenceOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  const int n = static_cast<int>(rig.cameras.size());
  if (n < 2 || n > kMaxCameras) {
    return InvalidArgument("correspondence: rig has " + std::to_string(n) + " cameras; need 2 to " +
                           std::to_string(kMaxCameras));
  }
  for (size_t i = 0; i < expected_per_marker.size(); ++i) {
    if (expected_per_marker[i] < 0) {
      return InvalidArgument("correspondence.expected_per_marker[" + std::to_string(i) +
                             "]: must be >= 0");
    }
  }
  CorrespondenceMatcher m;
  m.options_ = options;
  m.expected_ = std::move(expected_per_marker);
  for (const auto& cam : rig.cameras) {
    m.P_.push_back(cam.ProjectionMatrix());
    m.ray_from_pixel_.push_back(m.P_.back().leftCols<3>().inverse());
    m.centre_.push_back(cam.CentreInWorld());
  }
  m.F_.assign(n * n, Eigen::Matrix3d::Zero());
  for (int a = 0; a < n; ++a)
    for (int b = a + 1; b < n; ++b)
      m.F_[a * n + b] = FundamentalMatrix(rig.cameras[a], rig.cameras[b]);
  return m;
}

std::vector<MatchedMarker> CorrespondenceMatcher::Match(
    const std::vector<BlobObservation>& blobs) const {
  const int nc = num_cameras();
  std::vector<int> order;
  order.reserve(blobs.size());
  for (int i = 0; i < static_cast<int>(blobs.size()); ++i) {
    CVBAR_CHECK(blobs[i].camera >= 0 && blobs[i].camera < nc);
    if (blobs[i].marker >= 0 && blobs[i].pixel.allFinite()) order.push_back(i);
  }
  // Colour, camera, then pixel position: the matching never depends on the
  // order in which the front end listed its blobs.
  std::sort(order.begin(), order.end(), [&](int i, int j) {
    const BlobObservation& a = blobs[i];
    const BlobObservation& b = blobs[j];
    if (a.marker != b.marker) return a.marker < b.marker;
    if (a.camera != b.camera) return a.camera < b.camera;
    if (a.pixel.x() != b.pixel.x()) return a.pixel.x() < b.pixel.x();
    if (a.pixel.y() != b.pixel.y()) return a.pixel.y() < b.pixel.y();
    return i < j;
  });
  std::vector<MatchedMarker> out;
  std::vector<char> used(blobs.size(), 0);
  std::vector<Eigen::Vector3d> rays(blobs.size());
  for (size_t s = 0; s < order.size();) {
    ColourRun run;
    run.marker = blobs[order[s]].marker;
    run.order = order.data();
    size_t e = s;
    while (e < order.size() && blobs[order[e]].marker == run.marker) ++e;
    size_t k = s;
    for (int cam = 0; cam < nc; ++cam) {
      run.begin[cam] = static_cast<int>(k);
      while (k < e && blobs[order[k]].camera == cam) ++k;
      run.end[cam] = static_cast<int>(k);
    }
    MatchColour(blobs, run, &used, &rays, &out);
    s = e;
  }
  return out;
}

void CorrespondenceMatcher::MatchColour(const std::vector<BlobObservation>& blobs,
                                        const ColourRun& run, std::vector<char>* used,
                                        std::vector<Eigen::Vector3d>* rays,
                                        std::vector<MatchedMarker>* out) const {
  const int nc = num_cameras();
  const double epi_gate = options_.max_epipolar_px;
  const double rep_gate = options_.max_reprojection_px;
  const double margin = options_.ambiguity_margin_px;
  const int marker = run.marker;
  int expected = INT_MAX;
  if (marker < static_cast<int>(expected_.size()) && expected_[marker] > 0) {
    expected = expected_[marker];
  }
  int cams_with_blobs = 0;
  for (int cam = 0; cam < nc; ++cam) cams_with_blobs += run.end[cam] > run.begin[cam];
  if (cams_with_blobs < 2) return;
  int found = 0;

  // Stage 1: tracks seen consistently by >= 3 cameras.
  if (cams_with_blobs >= 3) {
    std::vector<Track> tracks;
    const Eigen::Vector3d* Cv[kMaxCameras];
    const Eigen::Vector3d* dv[kMaxCameras];
    // Unit ray direction of each blob of this colour, in the world frame.
    for (int cam = 0; cam < nc; ++cam) {
      for (int i = run.begin[cam]; i < run.end[cam]; ++i) {
        const int o = run.order[i];
        (*rays)[o] = (ray_from_pixel_[cam] * blobs[o].pixel.homogeneous()).normalized();
      }
    }
    for (int a = 0; a < nc; ++a) {
      for (int b = a + 1; b < nc; ++b) {
        for (int ia = run.begin[a]; ia < run.end[a]; ++ia) {
          for (int ib = run.begin[b]; ib < run.end[b]; ++ib) {
            const int ba = run.order[ia], bb = run.order[ib];
            // A track already holding both blobs came from an earlier pair.
            bool covered = false;
            for (const Track& t : tracks) covered |= t.blob[a] == ba && t.blob[b] == bb;
            if (covered) continue;
            if (SymmetricEpipolarDistance(F(a, b), blobs[ba].pixel, blobs[bb].pixel) > epi_gate) {
              continue;
            }
            Cv[0] = &centre_[a], Cv[1] = &centre_[b];
            dv[0] = &(*rays)[ba], dv[1] = &(*rays)[bb];
            Eigen::Vector3d X;
            Eigen::Vector2d q;
            if (!RayPoint(Cv, dv, 2, &X) || (X - centre_[a]).dot((*rays)[ba]) <= 0 ||
                (X - centre_[b]).dot((*rays)[bb]) <= 0) {
              continue;
            }
            Track t;
            t.blob.fill(-1);
            t.blob[a] = ba;
            t.blob[b] = bb;
            t.views = 2;
            for (int c = 0; c < nc; ++c) {
              if (c == a || c == b || run.begin[c] == run.end[c]) continue;
              if (!ProjectIdeal(P_[c], X, &q)) continue;
              double best = rep_gate;
              for (int ic = run.begin[c]; ic < run.end[c]; ++ic) {
                const double d = (blobs[run.order[ic]].pixel - q).norm();
                if (d < best) {
                  best = d;
                  t.blob[c] = run.order[ic];
                }
              }
              t.views += t.blob[c] >= 0;
            }
            // Re-triangulate from all views; drop the worst view while any is
            // off by more than the gate.
            while (t.views >= 3) {
              int n = 0;
              for (int c = 0; c < nc; ++c) {
                if (t.blob[c] < 0) continue;
                Cv[n] = &centre_[c];
                dv[n++] = &(*rays)[t.blob[c]];
              }
              if (!RayPoint(Cv, dv, n, &X)) {
                t.views = 0;
                break;
              }
              double sse = 0, worst = -1;
              int worst_cam = -1;
              for (int c = 0; c < nc; ++c) {
                if (t.blob[c] < 0) continue;
                const double d =
                    ProjectIdeal(P_[c], X, &q) ? (blobs[t.blob[c]].pixel - q).norm() : kInf;
                sse += d * d;
                if (d > worst) {
                  worst = d;
                  worst_cam = c;
                }
              }
              if (worst <= rep_gate) {
                t.rms_px = std::sqrt(sse / t.views);
                break;
              }
              t.blob[worst_cam] = -1;
              --t.views;
            }
            if (t.views >= 3) tracks.push_back(t);
          }
        }
      }
    }
    // The same track arises from each of its camera pairs: keep one.
    std::sort(tracks.begin(), tracks.end(),
              [](const Track& x, const Track& y) { return x.blob < y.blob; });
    tracks.erase(std::unique(tracks.begin(), tracks.end(),
                             [](const Track& x, const Track& y) { return x.blob == y.blob; }),
                 tracks.end());
    std::stable_sort(tracks.begin(), tracks.end(), [](const Track& x, const Track& y) {
      if (x.views != y.views) return x.views > y.views;
      return x.rms_px < y.rms_px;
    });
    auto shares_blob = [nc](const Track& x, const Track& y) {
      for (int c = 0; c < nc; ++c)
        if (x.blob[c] >= 0 && x.blob[c] == y.blob[c]) return true;
      return false;
    };
    for (size_t i = 0; i < tracks.size() && found < expected; ++i) {
      const Track& t = tracks[i];
      bool free = true;
      for (int c = 0; c < nc; ++c) free &= t.blob[c] < 0 || !(*used)[t.blob[c]];
      if (!free) continue;
      MatchedMarker m;
      m.marker = marker;
      m.cost_px = t.rms_px;
      for (int c = 0; c < nc; ++c) {
        if (t.blob[c] < 0) continue;
        m.views.emplace_back(c, blobs[t.blob[c]].pixel);
        m.observations.push_back(t.blob[c]);
        (*used)[t.blob[c]] = 1;
      }
      for (size_t j = 0; j < tracks.size() && !m.ambiguous; ++j) {
        m.ambiguous = j != i && tracks[j].views == t.views &&
                      tracks[j].rms_px <= t.rms_px + margin && shares_blob(t, tracks[j]);
      }
      out->push_back(std::move(m));
      ++found;
    }
  }

  // Stage 2: pairwise global assignment of what is left.
  std::vector<int> rows, cols;
  std::vector<double> cost;
  for (int a = 0; a < nc && found < expected; ++a) {
    for (int b = a + 1; b < nc && found < expected; ++b) {
      rows.clear();
      cols.clear();
      for (int i = run.begin[a]; i < run.end[a]; ++i)
        if (!(*used)[run.order[i]]) rows.push_back(run.order[i]);
      for (int j = run.begin[b]; j < run.end[b]; ++j)
        if (!(*used)[run.order[j]]) cols.push_back(run.order[j]);
      const int n = static_cast<int>(rows.size()), m = static_cast<int>(cols.size());
      if (n == 0 || m == 0) continue;
      cost.resize(n * m);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < m; ++j)
          cost[i * m + j] =
              SymmetricEpipolarDistance(F(a, b), blobs[rows[i]].pixel, blobs[cols[j]].pixel);
      const auto pairs = GatedAssignment(cost, n, m, epi_gate, expected - found);
      std::vector<char> row_taken(n, 0), col_taken(m, 0);
      for (const auto& [i, j] : pairs) row_taken[i] = col_taken[j] = 1;
      auto allowed = [&](int i, int j) { return cost[i * m + j] <= epi_gate; };
      for (size_t p = 0; p < pairs.size(); ++p) {
        const auto [i, j] = pairs[p];
        const double c = cost[i * m + j];
        bool ambiguous = false;
        // Swapping partners with another pair costs about the same...
        for (size_t q = 0; q < pairs.size() && !ambiguous; ++q) {
          const auto [i2, j2] = pairs[q];
          if (q == p || !allowed(i, j2) || !allowed(i2, j)) continue;
          ambiguous = cost[i * m + j2] + cost[i2 * m + j] - c - cost[i2 * m + j2] <= margin;
        }
        // ...or an unmatched blob would do about as well.
        for (int j2 = 0; j2 < m && !ambiguous; ++j2)
          ambiguous = !col_taken[j2] && allowed(i, j2) && cost[i * m + j2] - c <= margin;
        for (int i2 = 0; i2 < n && !ambiguous; ++i2)
          ambiguous = !row_taken[i2] && allowed(i2, j) && cost[i2 * m + j] - c <= margin;
        MatchedMarker mm;
        mm.marker = marker;
        mm.cost_px = c;
        mm.ambiguous = ambiguous;
        mm.views = {{a, blobs[rows[i]].pixel}, {b, blobs[cols[j]].pixel}};
        mm.observations = {rows[i], cols[j]};
        (*used)[rows[i]] = (*used)[cols[j]] = 1;
        out->push_back(std::move(mm));
        ++found;
      }
    }
  }
}

}  // namespace cvbar
