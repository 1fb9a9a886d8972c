// The canvas calibration's maps: from the decoded captures and the camera's
// pose, per projector the canvas -> projector grid (local affine fits), its
// inverse, and the usable rectangle lit by every projector.
#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "calib/canvas_calibration.h"

namespace cvbar {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Camera pixels within this distance of the footprint's edge are not fitted:
// the blur mixes them with the dark outside, which shifts their decoded
// phase inwards (the lit part's centroid), by up to a camera pixel.
constexpr int kEdgeErosionPx = 2;
// The fit's window is at most (2 x 16 + 1)^2 camera pixels (stack arrays).
constexpr int kMaxFitRadiusPx = 16;

// Ray through a (distorted) camera pixel, in the world frame.
Eigen::Vector3d RayInWorld(const CameraModel& cam, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d ideal = cam.UndistortPixel(pixel);
  return cam.camera_from_world.rotation.conjugate() *
         (cam.K.inverse() * Eigen::Vector3d(ideal.x(), ideal.y(), 1));
}

// Robust affine fit of the decoded (u, v) around camera point p (camera
// pixels within radius of its nearest pixel, valid in `use`): u = a + b dx +
// c dy; one rejection round of residuals above max(4 x median, 0.25 px).
bool FitAt(const DecodedProjector& d, const cv::Mat& use, double px, double py, int radius,
           cv::Vec2f* out) {
  const int cx = static_cast<int>(std::lround(px)), cy = static_cast<int>(std::lround(py));
  struct Sample {
    double dx, dy, u, v;
  };
  Sample samples[33 * 33];
  int n = 0;
  for (int y = std::max(0, cy - radius); y <= std::min(use.rows - 1, cy + radius); ++y) {
    const uchar* ok = use.ptr<uchar>(y);
    const cv::Vec2f* uv = d.uv.ptr<cv::Vec2f>(y);
    for (int x = std::max(0, cx - radius); x <= std::min(use.cols - 1, cx + radius); ++x)
      if (ok[x]) samples[n++] = {x - px, y - py, uv[x][0], uv[x][1]};
  }
  if (n < 6) return false;
  bool keep[33 * 33];
  std::fill(keep, keep + n, true);
  Eigen::Vector3d a_u, a_v;
  for (int round = 0; round < 2; ++round) {
    Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
    Eigen::Vector3d Atu = Eigen::Vector3d::Zero(), Atv = Eigen::Vector3d::Zero();
    int m = 0;
    for (int i = 0; i < n; ++i) {
      if (!keep[i]) continue;
      const Eigen::Vector3d row(1, samples[i].dx, samples[i].dy);
      AtA += row * row.transpose();
      Atu += row * samples[i].u;
      Atv += row * samples[i].v;
      ++m;
    }
    if (m < 6) return false;
    Eigen::LDLT<Eigen::Matrix3d> ldlt(AtA);
    if (ldlt.info() != Eigen::Success || std::abs(AtA.determinant()) < 1e-9) return false;
    a_u = ldlt.solve(Atu);
    a_v = ldlt.solve(Atv);
    if (round == 1) break;
    double res[33 * 33], sorted[33 * 33];
    int k = 0;
    for (int i = 0; i < n; ++i) {
      const double eu = a_u[0] + a_u[1] * samples[i].dx + a_u[2] * samples[i].dy - samples[i].u;
      const double ev = a_v[0] + a_v[1] * samples[i].dx + a_v[2] * samples[i].dy - samples[i].v;
      res[i] = std::hypot(eu, ev);
      sorted[k++] = res[i];
    }
    std::nth_element(sorted, sorted + k / 2, sorted + k);
    const double limit = std::max(4 * sorted[k / 2], 0.25);
    for (int i = 0; i < n; ++i) keep[i] = res[i] <= limit;
  }
  *out = cv::Vec2f(static_cast<float>(a_u[0]), static_cast<float>(a_v[0]));
  return true;
}

// Full-footprint grid of one projector: per cell, the fitted projector pixel
// (NaN outside) and whether the camera saw it lit (coverage).
struct Grid {
  double gx0 = 0, gy1 = 0, ppm = 0;  // left edge, top edge, resolution
  int rows = 0, cols = 0;
  cv::Point2d Centre(int r, int c) const { return {gx0 + (c + 0.5) / ppm, gy1 - (r + 0.5) / ppm}; }
};

struct ProjectorGrid {
  cv::Mat uv;       // CV_32FC2, NaN where not fitted
  cv::Mat covered;  // CV_8U
};

ProjectorGrid FitGrid(const DecodedProjector& d, cv::Size size, const Grid& g,
                      const cv::Mat& cell_in_camera, const CanvasOptions& o) {
  // Fitting uses the valid pixels eroded by kEdgeErosionPx (drops the partly
  // lit pixels at the footprint's edge, whose phase is biased); coverage uses the
  // valid pixels closed by 5 x 5 (fills isolated dropouts).
  cv::Mat fit_use, closed;
  cv::erode(d.valid, fit_use, cv::Mat::ones(2 * kEdgeErosionPx + 1, 2 * kEdgeErosionPx + 1, CV_8U));
  cv::morphologyEx(d.valid, closed, cv::MORPH_CLOSE, cv::Mat::ones(5, 5, CV_8U));
  ProjectorGrid pg;
  pg.uv = cv::Mat(g.rows, g.cols, CV_32FC2, cv::Scalar(kNaN, kNaN));
  pg.covered = cv::Mat::zeros(g.rows, g.cols, CV_8U);
  cv::parallel_for_(cv::Range(0, g.rows), [&](const cv::Range& rows) {
    for (int r = rows.start; r < rows.end; ++r) {
      const cv::Vec2f* cam = cell_in_camera.ptr<cv::Vec2f>(r);
      for (int c = 0; c < g.cols; ++c) {
        const float px = cam[c][0], py = cam[c][1];
        if (std::isnan(px)) continue;
        const int nx = static_cast<int>(std::lround(px)), ny = static_cast<int>(std::lround(py));
        if (!closed.at<uchar>(ny, nx)) continue;
        cv::Vec2f uv;
        if (FitAt(d, fit_use, px, py, o.fit_radius_px, &uv) ||
            FitAt(d, fit_use, px, py, o.fill_radius_px, &uv)) {
          pg.uv.at<cv::Vec2f>(r, c) = uv;
          // Lit where the fitted pixel is inside the projector's image: the
          // footprint's edge to a fraction of a camera pixel, where the
          // camera's lit/unlit threshold would put it a pixel or two out
          // (blur, partly lit pixels). Where the canvas itself ends, the
          // camera's threshold decides.
          pg.covered.at<uchar>(r, c) = uv[0] >= -0.5f && uv[1] >= -0.5f &&
                                       uv[0] <= size.width - 0.5f && uv[1] <= size.height - 0.5f;
        }
      }
    }
  });
  return pg;
}

// Piecewise-linear inverse of the grid: every grid quad's two triangles,
// rasterised in projector pixels, carry the canvas (x, y) by barycentric
// interpolation.
void InvertGrid(const Grid& g, const cv::Mat& uv, cv::Size projector, cv::Mat* p2c,
                cv::Mat* valid) {
  *p2c = cv::Mat(projector, CV_32FC2, cv::Scalar(kNaN, kNaN));
  *valid = cv::Mat::zeros(projector, CV_8U);
  auto raster = [&](const cv::Vec2f a, const cv::Vec2f b, const cv::Vec2f c, cv::Point2d pa,
                    cv::Point2d pb, cv::Point2d pc) {
    const double det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
    if (std::abs(det) < 1e-12) return;
    const int u0 = std::max(0, static_cast<int>(std::ceil(std::min({a[0], b[0], c[0]}))));
    const int u1 =
        std::min(projector.width - 1, static_cast<int>(std::floor(std::max({a[0], b[0], c[0]}))));
    const int v0 = std::max(0, static_cast<int>(std::ceil(std::min({a[1], b[1], c[1]}))));
    const int v1 =
        std::min(projector.height - 1, static_cast<int>(std::floor(std::max({a[1], b[1], c[1]}))));
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) {
        const double l1 = ((u - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (v - a[1])) / det;
        const double l2 = ((b[0] - a[0]) * (v - a[1]) - (u - a[0]) * (b[1] - a[1])) / det;
        const double l0 = 1 - l1 - l2;
        if (l0 < -1e-9 || l1 < -1e-9 || l2 < -1e-9) continue;
        const cv::Point2d p = l0 * pa + l1 * pb + l2 * pc;
        p2c->at<cv::Vec2f>(v, u) = cv::Vec2f(static_cast<float>(p.x), static_cast<float>(p.y));
        valid->at<uchar>(v, u) = 1;
      }
    }
  };
  for (int r = 0; r + 1 < g.rows; ++r) {
    for (int c = 0; c + 1 < g.cols; ++c) {
      const cv::Vec2f q00 = uv.at<cv::Vec2f>(r, c), q01 = uv.at<cv::Vec2f>(r, c + 1),
                      q10 = uv.at<cv::Vec2f>(r + 1, c), q11 = uv.at<cv::Vec2f>(r + 1, c + 1);
      if (std::isnan(q00[0]) || std::isnan(q01[0]) || std::isnan(q10[0]) || std::isnan(q11[0]))
        continue;
      const cv::Point2d p00 = g.Centre(r, c), p01 = g.Centre(r, c + 1), p10 = g.Centre(r + 1, c),
                        p11 = g.Centre(r + 1, c + 1);
      raster(q00, q01, q11, p00, p01, p11);
      raster(q00, q11, q10, p00, p11, p10);
    }
  }
}

}  // namespace

cv::Rect MaxRectangle(const cv::Mat& mask) {
  CVBAR_CHECK(mask.type() == CV_8U);
  std::vector<int> height(mask.cols + 1, 0), stack;
  long best = 0;
  cv::Rect rect;
  for (int r = 0; r < mask.rows; ++r) {
    const uchar* row = mask.ptr<uchar>(r);
    for (int c = 0; c < mask.cols; ++c) height[c] = row[c] ? height[c] + 1 : 0;
    height[mask.cols] = 0;  // sentinel flushes the stack
    stack.clear();
    for (int c = 0; c <= mask.cols; ++c) {
      while (!stack.empty() && height[stack.back()] >= height[c]) {
        const int h = height[stack.back()];
        stack.pop_back();
        const int left = stack.empty() ? 0 : stack.back() + 1;
        const long area = static_cast<long>(h) * (c - left);
        if (area > best) {
          best = area;
          rect = cv::Rect(left, r - h + 1, c - left, h);
        }
      }
      stack.push_back(c);
    }
  }
  return rect;
}

Status CanvasOptions::Check() const {
  if (pixels_per_metre != 0 && !(pixels_per_metre >= 10 && pixels_per_metre <= 10000))
    return InvalidArgument("pixels_per_metre: must be 0 (auto) or in [10, 10000]");
  if (fit_radius_px < 1 || fit_radius_px > kMaxFitRadiusPx)
    return InvalidArgument("fit_radius_px: must be in [1, 16]");
  if (fill_radius_px < fit_radius_px || fill_radius_px > kMaxFitRadiusPx)
    return InvalidArgument("fill_radius_px: must be in [fit_radius_px, 16]");
  return OkStatus();
}

Result<CanvasCalibration> ComputeCanvasCalibration(
    const CameraModel& camera, const std::vector<DecodedProjector>& decoded,
    const std::vector<cv::Size>& sizes, const CanvasOptions& options,
    const std::function<void(const std::string&)>& progress, const CanvasStepFn& step) {
  CVBAR_CHECK(decoded.size() == sizes.size() && !decoded.empty());
  CVBAR_RETURN_IF_ERROR(options.Check());
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  const int steps = 2 * static_cast<int>(decoded.size());
  int done = 0;
  auto stepped = [&](const char* stage) {
    ++done;
    return !step || step(done, steps, stage);
  };
  const Status cancelled(StatusCode::kCancelled, "canvas: cancelled");
  const Eigen::Vector3d origin = camera.CentreInWorld();
  auto plane_point = [&](double u, double v, Eigen::Vector2d* out) {
    const Eigen::Vector3d d = RayInWorld(camera, {u, v});
    if (std::abs(d.z()) < 1e-12) return false;
    const double t = -origin.z() / d.z();
    if (!(t > 0)) return false;
    *out = (origin + t * d).head<2>();
    return true;
  };
  // Resolution: the median of the projectors' px per metre (sqrt |det J| of
  // canvas -> projector) over a sparse set of valid camera pixels.
  double ppm = options.pixels_per_metre;
  if (ppm <= 0) {
    std::vector<double> densities;
    const int step = 8;
    for (const DecodedProjector& d : decoded) {
      for (int y = step; y + step < d.valid.rows; y += 4 * step) {
        for (int x = step; x + step < d.valid.cols; x += 4 * step) {
          if (!d.valid.at<uchar>(y, x) || !d.valid.at<uchar>(y, x + step) ||
              !d.valid.at<uchar>(y + step, x))
            continue;
          Eigen::Vector2d p0, px, py;
          if (!plane_point(x, y, &p0) || !plane_point(x + step, y, &px) ||
              !plane_point(x, y + step, &py))
            continue;
          const cv::Vec2f a = d.uv.at<cv::Vec2f>(y, x), b = d.uv.at<cv::Vec2f>(y, x + step),
                          c = d.uv.at<cv::Vec2f>(y + step, x);
          const double duv =
              std::abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
          const Eigen::Vector2d ex = px - p0, ey = py - p0;
          const double dxy = std::abs(ex.x() * ey.y() - ey.x() * ex.y());
          if (dxy > 0) densities.push_back(std::sqrt(duv / dxy));
        }
      }
    }
    if (densities.empty())
      return FailedPrecondition("canvas: no projector light decoded in the captures");
    std::nth_element(densities.begin(), densities.begin() + densities.size() / 2, densities.end());
    ppm = std::round(densities[densities.size() / 2]);
  }
  if (!(ppm >= 10 && ppm <= 10000))
    return InvalidArgument("canvas: pixels_per_metre " + std::to_string(ppm) +
                           " outside [10, 10000]");

  // The full grid: the bounding box of the camera's view of the plane.
  double bx0 = 1e9, bx1 = -1e9, by0 = 1e9, by1 = -1e9;
  for (int k = 0; k <= 32; ++k) {
    const double f = k / 32.0;
    const double w = camera.width - 1, h = camera.height - 1;
    for (const Eigen::Vector2d& px : {Eigen::Vector2d(f * w, 0), Eigen::Vector2d(f * w, h),
                                      Eigen::Vector2d(0, f * h), Eigen::Vector2d(w, f * h)}) {
      Eigen::Vector2d p;
      if (!plane_point(px.x(), px.y(), &p)) continue;
      bx0 = std::min(bx0, p.x());
      bx1 = std::max(bx1, p.x());
      by0 = std::min(by0, p.y());
      by1 = std::max(by1, p.y());
    }
  }
  bx0 = std::max(bx0, -10.0), bx1 = std::min(bx1, 10.0);
  by0 = std::max(by0, -10.0), by1 = std::min(by1, 10.0);
  if (!(bx1 > bx0 && by1 > by0))
    return FailedPrecondition("canvas: the camera does not see the plane z = 0");
  Grid g;
  g.ppm = ppm;
  g.gx0 = std::floor(bx0 * ppm) / ppm;
  g.gy1 = std::ceil(by1 * ppm) / ppm;
  g.cols = static_cast<int>(std::ceil((bx1 - g.gx0) * ppm));
  g.rows = static_cast<int>(std::ceil((g.gy1 - by0) * ppm));
  if (static_cast<double>(g.rows) * g.cols > 64e6)
    return InvalidArgument("canvas: pixels_per_metre " + std::to_string(ppm) + " makes a grid of " +
                           std::to_string(g.cols) + "x" + std::to_string(g.rows) +
                           " cells (too many)");
  say("canvas grid " + std::to_string(g.cols) + "x" + std::to_string(g.rows) + " at " +
      std::to_string(static_cast<int>(ppm)) + " px/m");
  // Each cell's camera pixel (NaN when outside the image).
  cv::Mat cell_in_camera(g.rows, g.cols, CV_32FC2, cv::Scalar(kNaN, kNaN));
  cv::parallel_for_(cv::Range(0, g.rows), [&](const cv::Range& rows) {
    for (int r = rows.start; r < rows.end; ++r) {
      for (int c = 0; c < g.cols; ++c) {
        const cv::Point2d p = g.Centre(r, c);
        Eigen::Vector2d px;
        if (!camera.Project({p.x, p.y, 0}, &px)) continue;
        if (px.x() < 0 || px.y() < 0 || px.x() > camera.width - 1 || px.y() > camera.height - 1)
          continue;
        cell_in_camera.at<cv::Vec2f>(r, c) =
            cv::Vec2f(static_cast<float>(px.x()), static_cast<float>(px.y()));
      }
    }
  });
  std::vector<ProjectorGrid> grids;
  cv::Mat all = cv::Mat::ones(g.rows, g.cols, CV_8U);
  for (size_t i = 0; i < decoded.size(); ++i) {
    say("fitting projector " + std::to_string(i) + " over the canvas");
    grids.push_back(FitGrid(decoded[i], sizes[i], g, cell_in_camera, options));
    all &= grids.back().covered;
    if (!stepped("fitting")) return cancelled;
  }
  const cv::Rect rect = MaxRectangle(all);
  if (rect.area() == 0) return FailedPrecondition("canvas: no area is lit by every projector");
  CanvasCalibration out;
  out.pixels_per_metre = ppm;
  out.x0 = g.gx0 + rect.x / ppm;
  out.x1 = g.gx0 + (rect.x + rect.width) / ppm;
  out.y1 = g.gy1 - rect.y / ppm;
  out.y0 = g.gy1 - (rect.y + rect.height) / ppm;
  for (size_t i = 0; i < decoded.size(); ++i) {
    say("inverting projector " + std::to_string(i));
    ProjectorCalibration p;
    p.name = "p" + std::to_string(i);
    p.width = sizes[i].width;
    p.height = sizes[i].height;
    p.canvas_to_projector = grids[i].uv(rect).clone();
    p.canvas_valid = grids[i].covered(rect).clone();
    InvertGrid(g, grids[i].uv, sizes[i], &p.projector_to_canvas, &p.projector_valid);
    out.projectors.push_back(std::move(p));
    if (!stepped("maps")) return cancelled;
  }
  return out;
}

}  // namespace cvbar
