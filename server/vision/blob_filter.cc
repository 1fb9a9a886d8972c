// Blob filter: connected components of the colour mask inside the regions of
// interest, their moments, and the sub-pixel refinement of each centroid
// against the disc's blurred edge profile (the profile table and the colour
// unmixer). Longer than 400 lines because the refinement's table, unmixer and
// solver exist only for it; they are kept beside the one loop that uses them.
#include "server/vision/blob_filter.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <opencv2/core/hal/intrin.hpp>

namespace cvbar {
namespace {

// Sum of k^2 for k = 0 .. n.
inline double SumSquares(double n) { return n * (n + 1.0) * (2.0 * n + 1.0) / 6.0; }

constexpr double kPi = 3.14159265358979323846;

// The edge fit's geometry, pixels (see the header).
constexpr double kCoreMargin = 2.5;     // core: this far inside the edge and more
constexpr double kBandIn = 2.5;         // fitted band: from this far inside ...
constexpr double kBandOut = 1.5;        // ... to this far outside the edge
constexpr double kBackgroundGap = 1.5;  // background read this far outside the edge
constexpr double kMinRadius = 3.5;      // smaller blobs keep the area centroid (core >= 1 px)
constexpr double kSigma0 = 0.75;        // initial edge width: blur ~0.7 and the pixel
constexpr int kMinSamples = 12;
constexpr int kMaxSamples = 256;  // larger bands are subsampled (cost bound)

// J^T W J (upper triangle, row-major) and J^T W res of the edge fit, and the
// number of samples with a non-zero weight.
struct NormalEquations {
  double h[10] = {}, g[4] = {};
  int n = 0;
};

// The blurred edge profile of the fit: tail(z) = Phi(-z) = erfc(z / sqrt 2) / 2
// and density(z) = exp(-z^2 / 2) / sqrt(2 pi), tabulated on [-5, 5] (linear
// interpolation, error < 1e-5).
class ProfileTable {
 public:
  ProfileTable() {
    for (int i = 0; i <= kN; ++i) {
      const double z = -kZ + i / kScale;
      tail_[i] = static_cast<float>(0.5 * std::erfc(z / std::sqrt(2.0)));
      density_[i] = static_cast<float>(std::exp(-0.5 * z * z) / std::sqrt(2.0 * kPi));
    }
  }
  // Clamped to the table's ends (where the profile is flat), branch-free.
  void Eval(float z, float* tail, float* density) const {
    const float t = std::clamp((z + static_cast<float>(kZ)) * static_cast<float>(kScale), 0.0f,
                               static_cast<float>(kN) - 0.001f);
    const int i = static_cast<int>(t);
    const float f = t - static_cast<float>(i);
    *tail = tail_[i] + f * (tail_[i + 1] - tail_[i]);
    *density = density_[i] + f * (density_[i + 1] - density_[i]);
  }

  // Normal equations of cover = tail((rho - r) * inv_s) over (cx, cy, r, sigma)
  // for the n samples (rho > 0), Tukey weights with cut-off 1/sqrt(inv_cut2)
  // (0: plain least squares).
  void Accumulate(const float* xs, const float* ys, const float* cover, int n, float cx, float cy,
                  float r, float inv_s, float inv_cut2, NormalEquations* eq) const {
    float h[10] = {}, g[4] = {}, count = 0.0f;
    int i = 0;
#if CV_SIMD128
    const cv::v_float32x4 vcx = cv::v_setall_f32(cx), vcy = cv::v_setall_f32(cy);
    const cv::v_float32x4 vr = cv::v_setall_f32(r), vinv_s = cv::v_setall_f32(inv_s);
    const cv::v_float32x4 vcut = cv::v_setall_f32(inv_cut2), one = cv::v_setall_f32(1.0f);
    const cv::v_float32x4 zero = cv::v_setzero_f32(), vz = cv::v_setall_f32(static_cast<float>(kZ));
    const cv::v_float32x4 vscale = cv::v_setall_f32(static_cast<float>(kScale));
    const cv::v_float32x4 vtop = cv::v_setall_f32(static_cast<float>(kN) - 0.001f);
    cv::v_float32x4 vh[10], vg[4], vcount = zero;
    for (auto& v : vh) v = zero;
    for (auto& v : vg) v = zero;
    for (; i + 4 <= n; i += 4) {
      const cv::v_float32x4 ex = cv::v_load(xs + i) - vcx, ey = cv::v_load(ys + i) - vcy;
      const cv::v_float32x4 rho = cv::v_sqrt(ex * ex + ey * ey);
      const cv::v_float32x4 inv_rho = one / rho;
      const cv::v_float32x4 z = (rho - vr) * vinv_s;
      const cv::v_float32x4 t = cv::v_min(cv::v_max((z + vz) * vscale, zero), vtop);
      const cv::v_int32x4 idx = cv::v_trunc(t);
      const cv::v_float32x4 f = t - cv::v_cvt_f32(idx);
      const cv::v_float32x4 t0 = cv::v_lut(tail_, idx), t1 = cv::v_lut(tail_ + 1, idx);
      const cv::v_float32x4 d0 = cv::v_lut(density_, idx), d1 = cv::v_lut(density_ + 1, idx);
      const cv::v_float32x4 res = cv::v_load(cover + i) - (t0 + f * (t1 - t0));
      cv::v_float32x4 w = cv::v_max(zero, one - res * res * vcut);
      w = w * w;
      vcount += cv::v_select(w > zero, one, zero);
      const cv::v_float32x4 phi = (d0 + f * (d1 - d0)) * vinv_s;
      const cv::v_float32x4 j[4] = {phi * ex * inv_rho, phi * ey * inv_rho, phi, phi * z};
      for (int a = 0, k = 0; a < 4; ++a) {
        const cv::v_float32x4 wj = w * j[a];
        vg[a] = cv::v_fma(wj, res, vg[a]);
        for (int b = a; b < 4; ++b, ++k) vh[k] = cv::v_fma(wj, j[b], vh[k]);
      }
    }
    for (int k = 0; k < 10; ++k) h[k] = cv::v_reduce_sum(vh[k]);
    for (int k = 0; k < 4; ++k) g[k] = cv::v_reduce_sum(vg[k]);
    count = cv::v_reduce_sum(vcount);
#endif
    for (; i < n; ++i) {
      const float ex = xs[i] - cx, ey = ys[i] - cy;
      const float rho = std::sqrt(ex * ex + ey * ey);
      const float z = (rho - r) * inv_s;
      float tail, density;
      Eval(z, &tail, &density);
      const float res = cover[i] - tail;
      float w = std::max(0.0f, 1.0f - res * res * inv_cut2);
      w *= w;
      count += w > 0.0f ? 1.0f : 0.0f;
      const float phi = density * inv_s;
      const float j[4] = {phi * ex / rho, phi * ey / rho, phi, phi * z};
      for (int a = 0, k = 0; a < 4; ++a) {
        g[a] += w * j[a] * res;
        for (int b = a; b < 4; ++b, ++k) h[k] += w * j[a] * j[b];
      }
    }
    for (int k = 0; k < 10; ++k) eq->h[k] = h[k];
    for (int k = 0; k < 4; ++k) eq->g[k] = g[k];
    eq->n = static_cast<int>(count + 0.5f);
  }

 private:
  static constexpr double kZ = 5.0, kScale = 64.0;
  static constexpr int kN = 640;
  float tail_[kN + 1], density_[kN + 1];
};

const ProfileTable& Profile() {
  static const ProfileTable table;
  return table;
}

// Bilinear BGR sample; (x, y) must lie inside [0, cols - 1] x [0, rows - 1].
inline Eigen::Vector3f Bilinear(const cv::Mat& bgr, float x, float y) {
  int ix = static_cast<int>(x), iy = static_cast<int>(y);
  ix = std::min(ix, bgr.cols - 2);
  iy = std::min(iy, bgr.rows - 2);
  const float fx = x - static_cast<float>(ix), fy = y - static_cast<float>(iy);
  const uint8_t* a = bgr.ptr<uint8_t>(iy) + 3 * ix;
  const uint8_t* b = bgr.ptr<uint8_t>(iy + 1) + 3 * ix;
  Eigen::Vector3f out;
  for (int c = 0; c < 3; ++c) {
    const float top = a[c] + fx * (static_cast<float>(a[3 + c]) - a[c]);
    const float bottom = b[c] + fx * (static_cast<float>(b[3 + c]) - b[c]);
    out[c] = top + fy * (bottom - top);
  }
  return out;
}

// Two-colour unmixing of a pixel across the ball's edge: p = beta * ball +
// gamma * background (least squares over B, G, R); its coverage is 1 - gamma
// whatever the shading beta. Not clamped: noise stays unbiased.
class Unmixer {
 public:
  explicit Unmixer(const Eigen::Vector3f& ball) : ball_(ball), bb_(ball.dot(ball)) {}
  bool ok() const { return bb_ >= 100.0f; }  // not black
  // False when ball and background are too alike to tell apart.
  bool Cover(const uint8_t* p, const Eigen::Vector3f& background, float* cover) const {
    const float bg = ball_.dot(background), gg = background.dot(background);
    const float det = bb_ * gg - bg * bg;
    // det / (bb * gg) = sin^2 of the angle between the colours.
    if (!(det > 0.02f * bb_ * gg)) return false;
    // gamma = w . p (Cramer's rule on the 2x2 normal equations).
    const Eigen::Vector3f w = (bb_ * background - bg * ball_) / det;
    *cover = 1.0f - (w[0] * p[0] + w[1] * p[1] + w[2] * p[2]);
    return true;
  }

 private:
  Eigen::Vector3f ball_;
  float bb_;
};

}  // namespace

Status BlobFilterOptions::Check() const {
  if (!(min_area >= 1.0)) return InvalidArgument("blobs.min_area: must be >= 1");
  if (!(max_area >= min_area)) return InvalidArgument("blobs.max_area: must be >= blobs.min_area");
  if (!(min_roundness >= 0.0 && min_roundness <= 1.0))
    return InvalidArgument("blobs.min_roundness: must be in [0, 1]");
  if (!(min_fill >= 0.0 && min_fill <= 1.0))
    return InvalidArgument("blobs.min_fill: must be in [0, 1]");
  if (max_blobs_per_marker < 1 || max_blobs_per_marker > 1000)
    return InvalidArgument("blobs.max_blobs_per_marker: must be in [1, 1000]");
  return OkStatus();
}

BlobFilter::BlobFilter(const BlobFilterOptions& options) : options_(options) {
  CVBAR_CHECK(options_.Check().ok());
}

int BlobFilter::FindRoot(int i) {
  while (runs_[i].parent != i) {
    runs_[i].parent = runs_[runs_[i].parent].parent;
    i = runs_[i].parent;
  }
  return i;
}

void BlobFilter::ScanRoi(const cv::Mat& labels, const cv::Rect& roi, int num_markers) {
  runs_.clear();
  row_first_run_.resize(roi.height + 1);
  const int reach = options_.eight_connected ? 1 : 0;
  for (int ry = 0; ry < roi.height; ++ry) {
    row_first_run_[ry] = static_cast<int>(runs_.size());
    const uint8_t* row = labels.ptr<uint8_t>(roi.y + ry) + roi.x;
    const int n = roi.width;
    int x = 0;
    while (x < n) {
      // Skip the unlabelled pixels, 16 at a time.
#if CV_SIMD128
      while (x + 16 <= n) {
        const unsigned nonzero =
            static_cast<unsigned>(cv::v_signmask(cv::v_load(row + x) != cv::v_setzero_u8()));
        if (nonzero != 0) {
          x += __builtin_ctz(nonzero);
          break;
        }
        x += 16;
      }
#endif
      while (x < n && row[x] == 0) ++x;
      if (x >= n) break;
      // Extend the run of this label.
      const uint8_t label = row[x];
      const int start = x;
#if CV_SIMD128
      const cv::v_uint8x16 same = cv::v_setall_u8(label);
      while (x + 16 <= n) {
        const unsigned differ =
            ~static_cast<unsigned>(cv::v_signmask(cv::v_load(row + x) == same)) & 0xffffu;
        if (differ != 0) {
          x += __builtin_ctz(differ);
          break;
        }
        x += 16;
      }
#endif
      while (x < n && row[x] == label) ++x;
      if (label <= num_markers) runs_.push_back({ry, start, x - 1, label, -1});
    }
    // Join with the runs of the previous row.
    if (ry > 0) {
      int p = row_first_run_[ry - 1];
      const int p_end = row_first_run_[ry];
      for (int c = row_first_run_[ry]; c < static_cast<int>(runs_.size()); ++c) {
        runs_[c].parent = c;
        const Run& r = runs_[c];
        while (p < p_end && runs_[p].x1 + reach < r.x0) ++p;
        for (int q = p; q < p_end && runs_[q].x0 <= r.x1 + reach; ++q) {
          if (runs_[q].label != r.label) continue;
          const int a = FindRoot(c), b = FindRoot(q);
          if (a != b) runs_[std::max(a, b)].parent = std::min(a, b);
        }
      }
    } else {
      for (int c = 0; c < static_cast<int>(runs_.size()); ++c) runs_[c].parent = c;
    }
  }
  row_first_run_[roi.height] = static_cast<int>(runs_.size());
}

void BlobFilter::Measure(const cv::Rect& roi, const cv::Size& image, std::vector<Blob>* out,
                         std::vector<cv::Rect>* cut) {
  const int n = static_cast<int>(runs_.size());
  slot_.assign(n, -1);
  accs_.clear();
  auto flush_span = [](Acc& a, int y, int x0, int x1) {
    const double len = x1 - x0 + 1;
    const double sum_x = len * (x0 + x1) * 0.5;
    a.n += len;
    a.sx += sum_x;
    a.sxx += SumSquares(x1) - SumSquares(x0 - 1.0);
    a.sy += len * y;
    a.syy += len * y * y;
    a.sxy += sum_x * y;
  };
  const bool fill = options_.fill_rows;
  for (int i = 0; i < n; ++i) {
    const Run& r = runs_[i];
    int& s = slot_[FindRoot(i)];
    if (s < 0) {
      s = static_cast<int>(accs_.size());
      accs_.push_back({r.label, 0, 0, 0, 0, 0, 0, static_cast<double>(r.x1 - r.x0 + 1), r.x0, r.y,
                       r.x1, r.y, r.y, r.x0, r.x1});
      if (!fill) flush_span(accs_[s], r.y, r.x0, r.x1);
      continue;
    }
    Acc& a = accs_[s];
    a.labelled += r.x1 - r.x0 + 1;
    a.x0 = std::min(a.x0, r.x0);
    a.x1 = std::max(a.x1, r.x1);
    a.y1 = std::max(a.y1, r.y);
    if (!fill) {
      flush_span(a, r.y, r.x0, r.x1);
    } else if (r.y == a.span_y) {
      a.span_x1 = r.x1;  // runs of a row come in x order
    } else {
      flush_span(a, a.span_y, a.span_x0, a.span_x1);
      a.span_y = r.y;
      a.span_x0 = r.x0;
      a.span_x1 = r.x1;
    }
  }
  const int min_cut_area = static_cast<int>(options_.min_area / 4.0);
  for (Acc& a : accs_) {
    if (fill) flush_span(a, a.span_y, a.span_x0, a.span_x1);
    Blob b;
    b.marker = a.label - 1;
    b.area = a.n;
    b.fill = std::min(1.0, a.labelled / a.n);
    // Coordinates are relative to the roi to keep the moments well conditioned.
    const double mx = a.sx / a.n, my = a.sy / a.n;
    b.centroid = Eigen::Vector2d(roi.x + mx, roi.y + my);
    b.bbox = cv::Rect(roi.x + a.x0, roi.y + a.y0, a.x1 - a.x0 + 1, a.y1 - a.y0 + 1);
    const double cxx = a.sxx / a.n - mx * mx + 1.0 / 12.0;
    const double cyy = a.syy / a.n - my * my + 1.0 / 12.0;
    const double cxy = a.sxy / a.n - mx * my;
    const double half_tr = 0.5 * (cxx + cyy);
    const double root = std::sqrt(std::max(0.0, 0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy));
    b.roundness = std::clamp((half_tr - root) / (half_tr + root), 0.0, 1.0);
    if (cut != nullptr && b.area >= min_cut_area) {
      const bool at_edge = (b.bbox.x == roi.x && roi.x > 0) || (b.bbox.y == roi.y && roi.y > 0) ||
                           (b.bbox.br().x == roi.br().x && roi.br().x < image.width) ||
                           (b.bbox.br().y == roi.br().y && roi.br().y < image.height);
      if (at_edge) cut->push_back(b.bbox);
    }
    out->push_back(b);
  }
}

void BlobFilter::Refine(const cv::Mat& labels, const cv::Mat& bgr, Blob* blob) {
  const double r0 = std::sqrt(blob->area / kPi);
  if (r0 < kMinRadius) return;
  const uint8_t want = static_cast<uint8_t>(blob->marker + 1);
  // Coordinates relative to the area centroid keep the floats well conditioned.
  const Eigen::Vector2d origin = blob->centroid;
  double cx = 0.0, cy = 0.0, r = r0, sigma = kSigma0;
  const float max_x = static_cast<float>(bgr.cols - 1), max_y = static_cast<float>(bgr.rows - 1);
  Eigen::Vector3f ball = Eigen::Vector3f::Zero();
  for (int pass = 0; pass < 2; ++pass) {
    const double ax = origin.x() + cx, ay = origin.y() + cy;
    // The pixels [first, last] (clipped to the image) of the row dy below the
    // centre within sqrt(radius2) of it; false when there are none.
    auto span = [&](double dy, double radius2, int* first, int* last) {
      const double h2 = radius2 - dy * dy;
      if (h2 < 0.0) return false;
      const double h = std::sqrt(h2);
      *first = std::max(0, static_cast<int>(std::ceil(ax - h)));
      *last = std::min(bgr.cols - 1, static_cast<int>(std::floor(ax + h)));
      return *first <= *last;
    };
    if (pass == 0) {
      // The ball's colour: mean of the labelled core.
      const double core = r - kCoreMargin;
      const double core2 = core * core;
      int n_core = 0;
      const int cy0 = std::max(0, static_cast<int>(std::ceil(ay - core)));
      const int cy1 = std::min(bgr.rows - 1, static_cast<int>(std::floor(ay + core)));
      for (int y = cy0; y <= cy1; ++y) {
        int first, last;
        if (!span(y - ay, core2, &first, &last)) continue;
        const uint8_t* row = bgr.ptr<uint8_t>(y);
        const uint8_t* lab = labels.ptr<uint8_t>(y);
        for (int x = first; x <= last; ++x) {
          if (lab[x] != want) continue;
          ball += Eigen::Vector3f(row[3 * x], row[3 * x + 1], row[3 * x + 2]);
          ++n_core;
        }
      }
      if (n_core < 3) return;
      ball /= static_cast<float>(n_core);
    }
    Unmixer unmix(ball);
    if (!unmix.ok()) return;
    // Coverage of every pixel in the band, against the background right
    // behind it (read on its ray from the centre, kBackgroundGap outside).
    const double in = r - kBandIn, out = r + kBandOut;
    const double in2 = in > 0.0 ? in * in : -1.0, out2 = out * out;
    const int step = std::max(
        1, static_cast<int>(std::ceil(2.0 * kPi * r * (kBandIn + kBandOut) / kMaxSamples)));
    const float gap = static_cast<float>(r + kBackgroundGap);
    const float fax = static_cast<float>(ax), fay = static_cast<float>(ay);
    const float ox = static_cast<float>(origin.x()), oy = static_cast<float>(origin.y());
    edge_x_.clear();
    edge_y_.clear();
    edge_cover_.clear();
    auto add = [&](const uint8_t* row, int y, int x) {
      const float dx = static_cast<float>(x) - fax, dy = static_cast<float>(y) - fay;
      const float rho2 = dx * dx + dy * dy;
      if (rho2 < 1e-6f) return;
      const float scale = gap / std::sqrt(rho2);
      const float bx = fax + dx * scale, by = fay + dy * scale;
      if (!(bx >= 0.0f && by >= 0.0f && bx <= max_x && by <= max_y)) return;
      float cover;
      if (!unmix.Cover(row + 3 * x, Bilinear(bgr, bx, by), &cover)) return;
      edge_x_.push_back(static_cast<float>(x) - ox);
      edge_y_.push_back(static_cast<float>(y) - oy);
      edge_cover_.push_back(cover);
    };
    const int by0 = std::max(0, static_cast<int>(std::ceil(ay - out)));
    const int by1 = std::min(bgr.rows - 1, static_cast<int>(std::floor(ay + out)));
    for (int y = by0; y <= by1; ++y) {
      int first, last, inner_first = 1, inner_last = 0;
      if (!span(y - ay, out2, &first, &last)) continue;
      span(y - ay, in2, &inner_first, &inner_last);
      const uint8_t* row = bgr.ptr<uint8_t>(y);
      for (int x = first; x <= last; ++x) {
        if (x == inner_first && inner_first <= inner_last) x = inner_last + 1;
        if (x > last) break;
        if (step > 1 && (x + 3 * y) % step != 0) continue;
        add(row, y, x);
      }
    }
    if (static_cast<int>(edge_x_.size()) < kMinSamples) return;
    // Robust Gauss-Newton on (cx, cy, r, sigma) of cover = Phi((r - rho) / sigma).
    // First pass: plain least squares from the area centroid, then Tukey
    // weights with a cut-off of 0.5 (gross outliers). Second pass, with the
    // background re-read around that disc: 0.5, then 0.2 iterated to its
    // fixed point: as pixels of a wrong background drop out the disc moves
    // and exposes more of them, so it converges slowly (10-20 steps where the
    // edge is partly corrupted, 2-3 elsewhere); stopping early leaves a
    // result that depends on the iteration count.
    struct Stage {
      float cut;
      int iterations;
    };
    static constexpr Stage kStages[2][2] = {{{0.0f, 6}, {0.5f, 6}}, {{0.5f, 4}, {0.2f, 30}}};
    const ProfileTable& table = Profile();
    for (const Stage& stage : kStages[pass]) {
      const float inv_cut2 = stage.cut > 0.0f ? 1.0f / (stage.cut * stage.cut) : 0.0f;
      for (int it = 0; it < stage.iterations; ++it) {
        NormalEquations eq;
        table.Accumulate(edge_x_.data(), edge_y_.data(), edge_cover_.data(),
                         static_cast<int>(edge_x_.size()), static_cast<float>(cx),
                         static_cast<float>(cy), static_cast<float>(r),
                         static_cast<float>(1.0 / sigma), inv_cut2, &eq);
        if (eq.n < kMinSamples) return;
        Eigen::Matrix4d H;
        for (int a = 0, k = 0; a < 4; ++a)
          for (int b = a; b < 4; ++b, ++k) H(a, b) = H(b, a) = eq.h[k];
        const Eigen::Vector4d g(eq.g[0], eq.g[1], eq.g[2], eq.g[3]);
        const Eigen::Vector4d d = H.ldlt().solve(g);
        if (!d.allFinite()) return;
        cx += d[0];
        cy += d[1];
        r += d[2];
        sigma = std::clamp(sigma + d[3], 0.2, 3.0);
        if (!(r > 1.0)) return;
        if (std::abs(d[0]) + std::abs(d[1]) + std::abs(d[2]) < 1e-4) break;
      }
    }
  }
  if (std::hypot(cx, cy) > std::max(1.5, 0.3 * r0) || r < 0.5 * r0 || r > 1.5 * r0 + 1.0) return;
  blob->centroid = origin + Eigen::Vector2d(cx, cy);
  blob->edge_radius = r;
  blob->edge_sigma = sigma;
}

void BlobFilter::Find(const cv::Mat& labels, const cv::Mat& bgr, const std::vector<cv::Rect>& rois,
                      const std::vector<MarkerColour>& markers, std::vector<Blob>* blobs,
                      std::vector<cv::Rect>* cut) {
  CVBAR_CHECK(labels.type() == CV_8UC1);
  const bool refine = options_.subpixel && !bgr.empty();
  if (refine) CVBAR_CHECK(bgr.type() == CV_8UC3 && bgr.size() == labels.size());
  const int num_markers = static_cast<int>(markers.size());
  blobs->clear();
  candidates_.clear();
  if (cut != nullptr) cut->clear();
  const cv::Rect bounds(0, 0, labels.cols, labels.rows);
  for (const cv::Rect& roi_in : rois) {
    const cv::Rect roi = roi_in & bounds;
    if (roi.area() <= 0) continue;
    ScanRoi(labels, roi, num_markers);
    Measure(roi, labels.size(), &candidates_, cut);
  }
  // Gate, then the largest max_blobs_per_marker of each marker.
  size_t kept = 0;
  for (const Blob& b : candidates_) {
    if (b.area < options_.min_area || b.area > options_.max_area) continue;
    if (b.roundness < options_.min_roundness) continue;
    if (b.fill < options_.min_fill) continue;
    candidates_[kept++] = b;
  }
  candidates_.resize(kept);
  std::sort(candidates_.begin(), candidates_.end(), [](const Blob& a, const Blob& b) {
    return a.marker != b.marker ? a.marker < b.marker : a.area > b.area;
  });
  int current = -1, count = 0;
  for (const Blob& b : candidates_) {
    if (b.marker != current) {
      current = b.marker;
      count = 0;
    }
    if (count++ < options_.max_blobs_per_marker) blobs->push_back(b);
  }
  if (refine) {
    for (Blob& b : *blobs) Refine(labels, bgr, &b);
  }
}

}  // namespace cvbar
