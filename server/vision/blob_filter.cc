#include "server/vision/blob_filter.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core/hal/intrin.hpp>

namespace cvbar {
namespace {

// Sum of k^2 for k = 0 .. n.
inline double SumSquares(double n) { return n * (n + 1.0) * (2.0 * n + 1.0) / 6.0; }

// Pixels along one line (row or column) of a BGR image.
struct Line {
  const uint8_t* origin;  // the line's pixel 0
  ptrdiff_t stride;       // bytes between consecutive pixels of the line
  int n;                  // pixels on the line
  Eigen::Vector3f operator()(int k) const {
    const uint8_t* p = origin + k * stride;
    return Eigen::Vector3f(p[0], p[1], p[2]);
  }
};

// Coverage estimator for the pixels across one end of a chord: a pixel there
// mixes the ball's colour (shaded by an unknown factor) and the background,
// p = beta * inside + gamma * outside, so its coverage is 1 - gamma whatever
// the shading. Solved by least squares on the three channels.
class EndCoverage {
 public:
  // False when the two colours are too alike to tell apart.
  bool Init(const Eigen::Vector3f& inside, const Eigen::Vector3f& outside) {
    const float cc = inside.dot(inside), cx = inside.dot(outside), xx = outside.dot(outside);
    const float det = cc * xx - cx * cx;
    // det / (cc * xx) = sin^2 of the angle between the colours.
    if (!(det > 0.02f * cc * xx) || cc < 100.0f) return false;
    // gamma = w . p (Cramer's rule on the 2x2 normal equations).
    w_ = (cc * outside - cx * inside) / det;
    return true;
  }
  float operator()(const Eigen::Vector3f& p) const {
    return std::clamp(1.0f - w_.dot(p), 0.0f, 1.0f);
  }

 private:
  Eigen::Vector3f w_ = Eigen::Vector3f::Zero();
};

// Sub-pixel ends [lo, hi] of the chord whose first and last labelled pixels
// are a and b. False when the chord is too short, too near the line's ends or
// without colour contrast.
bool ChordEnds(const Line& line, int a, int b, double* lo, double* hi) {
  // The ball's colour is read 3 px inside the first labelled pixel (its
  // chromaticity does not change with shading); the background 4 and 5 px
  // outside, extrapolated linearly 1.5 px towards the ball so that a textured
  // background's gradient is followed. Tuned on shaded, blurred (sigma 0.8),
  // noisy (sigma 2) balls on a textured background.
  constexpr int kIn = 3, kOut = 4;
  constexpr float kExtrapolate = 1.5f;
  if (b - a < 2 * kIn || a - kOut - 1 < 0 || b + kOut + 1 >= line.n) return false;
  const Eigen::Vector3f out_l =
      line(a - kOut) + kExtrapolate * (line(a - kOut) - line(a - kOut - 1));
  const Eigen::Vector3f out_r =
      line(b + kOut) + kExtrapolate * (line(b + kOut) - line(b + kOut + 1));
  EndCoverage left, right;
  if (!left.Init(line(a + kIn), out_l) || !right.Init(line(b - kIn), out_r)) return false;
  float cover_l = 0.0f, cover_r = 0.0f;
  for (int k = a - kOut + 1; k < a + kIn; ++k) cover_l += left(line(k));
  for (int k = b - kIn + 1; k < b + kOut; ++k) cover_r += right(line(k));
  *lo = a + kIn - 0.5 - cover_l;
  *hi = b - kIn + 0.5 + cover_r;
  return *hi > *lo;
}

}  // namespace

Status BlobFilterOptions::Check() const {
  if (!(min_area >= 1.0)) return InvalidArgument("blobs.min_area: must be >= 1");
  if (!(max_area >= min_area)) return InvalidArgument("blobs.max_area: must be >= blobs.min_area");
  if (!(min_roundness >= 0.0 && min_roundness <= 1.0))
    return InvalidArgument("blobs.min_roundness: must be in [0, 1]");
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
      accs_.push_back({r.label, 0, 0, 0, 0, 0, 0, r.x0, r.y, r.x1, r.y, r.y, r.x0, r.x1});
      if (!fill) flush_span(accs_[s], r.y, r.x0, r.x1);
      continue;
    }
    Acc& a = accs_[s];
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
  const uint8_t want = static_cast<uint8_t>(blob->marker + 1);
  const cv::Rect& box = blob->bbox;
  double w = 0.0, wc = 0.0;
  // Rows: the x coordinate.
  for (int y = box.y; y < box.y + box.height; ++y) {
    const uint8_t* row = labels.ptr<uint8_t>(y);
    int a = box.x, b = box.x + box.width - 1;
    while (a <= b && row[a] != want) ++a;
    while (b > a && row[b] != want) --b;
    if (a > b) continue;
    double lo, hi;
    if (!ChordEnds(Line{bgr.ptr<uint8_t>(y), 3, bgr.cols}, a, b, &lo, &hi)) continue;
    w += hi - lo;
    wc += (hi - lo) * 0.5 * (lo + hi);
  }
  if (w > 0.0) blob->centroid.x() = wc / w;
  // Columns: the y coordinate.
  w = wc = 0.0;
  const ptrdiff_t lstep = static_cast<ptrdiff_t>(labels.step[0]);
  for (int x = box.x; x < box.x + box.width; ++x) {
    const uint8_t* col = labels.ptr<uint8_t>(0) + x;
    int a = box.y, b = box.y + box.height - 1;
    while (a <= b && col[a * lstep] != want) ++a;
    while (b > a && col[b * lstep] != want) --b;
    if (a > b) continue;
    double lo, hi;
    const Line line{bgr.ptr<uint8_t>(0) + 3 * x, static_cast<ptrdiff_t>(bgr.step[0]), bgr.rows};
    if (!ChordEnds(line, a, b, &lo, &hi)) continue;
    w += hi - lo;
    wc += (hi - lo) * 0.5 * (lo + hi);
  }
  if (w > 0.0) blob->centroid.y() = wc / w;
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
