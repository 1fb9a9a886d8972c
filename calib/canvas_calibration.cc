#include "calib/canvas_calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "server/base/file_util.h"
#include "server/sim/canvas_rig.h"

namespace cvbar {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Camera pixels within this distance of the footprint's edge are not fitted:
// the blur mixes them with the dark outside, which shifts their decoded
// phase inwards (the lit part's centroid), by up to a camera pixel.
constexpr int kEdgeErosionPx = 2;
// The fit's window is at most (2 x 16 + 1)^2 camera pixels (stack arrays).
constexpr int kMaxFitRadiusPx = 16;

std::string TwoDigits(int b) {
  char s[16];
  std::snprintf(s, sizeof s, "%02d", b);
  return s;
}

// OpenCV's message without the "OpenCV(4.x) file:line: error:" prefix and
// newlines: one line.
std::string OneLine(const cv::Exception& e) {
  std::string m = e.msg.empty() ? e.what() : e.msg;
  std::replace(m.begin(), m.end(), '\n', ' ');
  return m;
}

// Ray through a (distorted) camera pixel, in the world frame.
Eigen::Vector3d RayInWorld(const CameraModel& cam, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d ideal = cam.UndistortPixel(pixel);
  return cam.camera_from_world.rotation.conjugate() *
         (cam.K.inverse() * Eigen::Vector3d(ideal.x(), ideal.y(), 1));
}

// Gray-code stripe index -> binary.
int FromGray(int g) {
  for (int shift = 1; shift < 32; shift <<= 1) g ^= g >> shift;
  return g;
}

}  // namespace

// ---- Patterns ----

int PatternSet::Bits(int extent) const {
  const int stripes = (extent + quantum_px() - 1) / quantum_px();
  int bits = 1;
  while ((1 << bits) < stripes) ++bits;
  return bits;
}

std::vector<std::string> PatternSet::Names() const {
  std::vector<std::string> n = {"white", "black"};
  for (const char* axis : {"col", "row"}) {
    const int bits = Bits(std::string(axis) == "col" ? width : height);
    for (int b = 0; b < bits; ++b) {
      n.push_back(std::string("gray_") + axis + "_" + TwoDigits(b));
      n.push_back(std::string("gray_") + axis + "_" + TwoDigits(b) + "_inv");
    }
    for (int k = 0; k < phase_steps; ++k)
      n.push_back(std::string("phase_") + axis + "_" + std::to_string(k));
  }
  return n;
}

std::vector<cv::Mat> PatternSet::Images() const {
  std::vector<cv::Mat> out;
  out.emplace_back(height, width, CV_8UC1, cv::Scalar(255));
  out.emplace_back(height, width, CV_8UC1, cv::Scalar(0));
  const int q = quantum_px();
  for (int axis = 0; axis < 2; ++axis) {
    const int extent = axis == 0 ? width : height;
    const int bits = Bits(extent);
    // One row (or column) of values along the axis, then broadcast.
    auto broadcast = [&](const std::vector<uchar>& line) {
      cv::Mat img(height, width, CV_8UC1);
      for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) img.at<uchar>(y, x) = line[axis == 0 ? x : y];
      return img;
    };
    for (int b = 0; b < bits; ++b) {
      std::vector<uchar> on(extent), off(extent);
      for (int c = 0; c < extent; ++c) {
        const int i = c / q, gray = i ^ (i >> 1);
        const bool bit = (gray >> (bits - 1 - b)) & 1;
        on[c] = bit ? 255 : 0;
        off[c] = bit ? 0 : 255;
      }
      out.push_back(broadcast(on));
      out.push_back(broadcast(off));
    }
    for (int k = 0; k < phase_steps; ++k) {
      std::vector<uchar> line(extent);
      for (int c = 0; c < extent; ++c) {
        const double a = 2 * M_PI * c / period_px - 2 * M_PI * k / phase_steps;
        line[c] = cv::saturate_cast<uchar>(255.0 * (0.5 + 0.5 * std::cos(a)));
      }
      out.push_back(broadcast(line));
    }
  }
  return out;
}

Status PatternSet::Check() const {
  if (width < 16 || width > 16384 || height < 16 || height > 16384)
    return InvalidArgument("projector size: must be in [16, 16384] x [16, 16384]");
  if (period_px < 8 || period_px % 4 != 0 || period_px > 256)
    return InvalidArgument("period_px: must be a multiple of 4 in [8, 256]");
  if (phase_steps < 3 || phase_steps > 16)
    return InvalidArgument("phase_steps: must be in [3, 16]");
  return OkStatus();
}

std::string CaptureName(int projector, const std::string& pattern) {
  return "p" + std::to_string(projector) + "_" + pattern + ".png";
}

// ---- Decoding ----

DecodedProjector DecodePatterns(const std::vector<cv::Mat>& captures, const PatternSet& set,
                                const DecodeOptions& options) {
  CVBAR_CHECK(captures.size() == set.Names().size());
  const cv::Size size = captures[0].size();
  for (const cv::Mat& m : captures) CVBAR_CHECK(m.type() == CV_8UC1 && m.size() == size);
  DecodedProjector d;
  d.uv = cv::Mat(size, CV_32FC2, cv::Scalar(kNaN, kNaN));
  d.valid = cv::Mat::zeros(size, CV_8U);
  const int bits[2] = {set.Bits(set.width), set.Bits(set.height)};
  const int extent[2] = {set.width, set.height};
  const int q = set.quantum_px(), period = set.period_px, steps = set.phase_steps;
  std::vector<double> cs(steps), sn(steps);
  for (int k = 0; k < steps; ++k) {
    cs[k] = std::cos(2 * M_PI * k / steps);
    sn[k] = std::sin(2 * M_PI * k / steps);
  }
  // Index of the first capture of each axis' block.
  const int first[2] = {2, 2 + 2 * bits[0] + steps};
  cv::parallel_for_(cv::Range(0, size.height), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < size.width; ++x) {
        const double white = captures[0].at<uchar>(y, x), black = captures[1].at<uchar>(y, x);
        const double contrast = white - black;
        if (contrast < options.min_contrast) continue;
        float pos[2];
        bool ok = true;
        for (int axis = 0; axis < 2 && ok; ++axis) {
          int gray = 0;
          const int base = first[axis];
          for (int b = 0; b < bits[axis]; ++b) {
            const int on = captures[base + 2 * b].at<uchar>(y, x);
            const int off = captures[base + 2 * b + 1].at<uchar>(y, x);
            gray = (gray << 1) | (on > off ? 1 : 0);
          }
          const double coarse = FromGray(gray) * q + q / 2.0 - 0.5;
          double S = 0, C = 0;
          const int pb = base + 2 * bits[axis];
          for (int k = 0; k < steps; ++k) {
            const double v = captures[pb + k].at<uchar>(y, x);
            S += v * sn[k];
            C += v * cs[k];
          }
          const double modulation = 2.0 / steps * std::sqrt(S * S + C * C);
          if (modulation < options.min_modulation * contrast) {
            ok = false;
            break;
          }
          double p = std::atan2(S, C) / (2 * M_PI) * period;
          if (p < 0) p += period;
          const double u = p + period * std::round((coarse - p) / period);
          if (u < -0.5 || u > extent[axis] - 0.5) ok = false;
          pos[axis] = static_cast<float>(u);
        }
        if (!ok) continue;
        d.uv.at<cv::Vec2f>(y, x) = cv::Vec2f(pos[0], pos[1]);
        d.valid.at<uchar>(y, x) = 1;
      }
    }
  });
  return d;
}

Result<std::vector<cv::Mat>> LoadCaptures(const std::string& dir, int projector,
                                          const PatternSet& set, cv::Size camera_size) {
  std::vector<cv::Mat> out;
  for (const std::string& name : set.Names()) {
    const std::string path = (std::filesystem::path(dir) / CaptureName(projector, name)).string();
    if (!std::filesystem::exists(path))
      return NotFound(path + ": missing capture of pattern " + name);
    cv::Mat img;
    try {
      img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      return InvalidArgument(path + ": cannot read the image: " + OneLine(e));
    }
    if (img.empty()) return InvalidArgument(path + ": cannot read the image");
    if (img.size() != camera_size)
      return InvalidArgument(path + ": image is " + std::to_string(img.cols) + "x" +
                             std::to_string(img.rows) + ", the camera is " +
                             std::to_string(camera_size.width) + "x" +
                             std::to_string(camera_size.height));
    out.push_back(img);
  }
  return out;
}

// ---- Maps ----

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

namespace {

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

Result<CanvasCalibration> ComputeCanvasCalibration(
    const CameraModel& camera, const std::vector<DecodedProjector>& decoded,
    const std::vector<cv::Size>& sizes, const CanvasOptions& options,
    const std::function<void(const std::string&)>& progress) {
  CVBAR_CHECK(decoded.size() == sizes.size() && !decoded.empty());
  CVBAR_RETURN_IF_ERROR(options.Check());
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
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
  }
  return out;
}

// ---- Report ----

Status WriteCanvasReport(const CanvasCalibration& c, const CameraModel& camera,
                         const cv::Mat& camera_image, const std::string& path) {
  cv::Mat top;
  if (camera_image.empty())
    top = cv::Mat(camera.height, camera.width, CV_8UC3, cv::Scalar(24, 24, 24));
  else if (camera_image.channels() == 1)
    cv::cvtColor(camera_image, top, cv::COLOR_GRAY2BGR);
  else
    top = camera_image.clone();
  // The usable rectangle's outline, sampled so lens distortion bends it.
  std::vector<cv::Point> outline;
  const cv::Mat k = c.CornersInWorld();
  for (int e = 0; e < 4; ++e) {
    const int f = (e + 1) % 4;
    for (int s = 0; s < 32; ++s) {
      const double t = s / 32.0;
      const Eigen::Vector3d p((1 - t) * k.at<double>(e, 0) + t * k.at<double>(f, 0),
                              (1 - t) * k.at<double>(e, 1) + t * k.at<double>(f, 1), 0);
      Eigen::Vector2d px;
      if (camera.Project(p, &px))
        outline.emplace_back(static_cast<int>(px.x()), static_cast<int>(px.y()));
    }
  }
  if (!outline.empty()) cv::polylines(top, outline, true, cv::Scalar(0, 220, 0), 2, cv::LINE_AA);
  char text[160];
  std::snprintf(text, sizeof text, "usable %.3f x %.3f m, %.0f px/m, %zu projectors", c.width_m(),
                c.height_m(), c.pixels_per_metre, c.projectors.size());
  cv::putText(top, text, cv::Point(10, 24), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 220, 0), 1,
              cv::LINE_AA);
  // Below, per projector: its canvas -> projector map (u -> red, v ->
  // green), the displacement from the map's best-fit homography (what a
  // flat canvas and ideal optics would give; hue: direction, brightness:
  // length, up to the printed maximum) and the valid mask (invalid red).
  const int per = 3;
  const int tile_w = top.cols / static_cast<int>(per * std::max<size_t>(1, c.projectors.size()));
  std::vector<cv::Mat> tiles;
  for (const ProjectorCalibration& p : c.projectors) {
    const cv::Mat& m = p.canvas_to_projector;
    cv::Mat field(m.size(), CV_8UC3, cv::Scalar(0, 0, 0));
    std::vector<cv::Point2f> from, to;
    const int stride = std::max(1, std::min(m.rows, m.cols) / 40);
    for (int r = 0; r < m.rows; ++r)
      for (int col = 0; col < m.cols; ++col) {
        const cv::Vec2f uv = m.at<cv::Vec2f>(r, col);
        if (!p.canvas_valid.at<uchar>(r, col) || std::isnan(uv[0])) continue;
        field.at<cv::Vec3b>(r, col) =
            cv::Vec3b(64, cv::saturate_cast<uchar>(255.0 * uv[1] / p.height),
                      cv::saturate_cast<uchar>(255.0 * uv[0] / p.width));
        if (r % stride == 0 && col % stride == 0) {
          from.emplace_back(static_cast<float>(col), static_cast<float>(r));
          to.emplace_back(uv[0], uv[1]);
        }
      }
    cv::Mat displacement(m.size(), CV_8UC3, cv::Scalar(0, 0, 0));
    double max_px = 0;
    if (from.size() >= 4) {
      const cv::Mat H = cv::findHomography(from, to, 0);
      if (!H.empty()) {
        cv::Mat d(m.size(), CV_32FC2, cv::Scalar(0, 0));
        for (int r = 0; r < m.rows; ++r)
          for (int col = 0; col < m.cols; ++col) {
            const cv::Vec2f uv = m.at<cv::Vec2f>(r, col);
            if (!p.canvas_valid.at<uchar>(r, col) || std::isnan(uv[0])) continue;
            const cv::Mat x = H * (cv::Mat_<double>(3, 1) << col, r, 1);
            const double w = x.at<double>(2);
            const cv::Vec2f e(static_cast<float>(uv[0] - x.at<double>(0) / w),
                              static_cast<float>(uv[1] - x.at<double>(1) / w));
            d.at<cv::Vec2f>(r, col) = e;
            max_px = std::max<double>(max_px, std::hypot(e[0], e[1]));
          }
        for (int r = 0; r < m.rows; ++r)
          for (int col = 0; col < m.cols; ++col) {
            const cv::Vec2f e = d.at<cv::Vec2f>(r, col);
            const double len = std::hypot(e[0], e[1]);
            if (len == 0 || max_px == 0) continue;
            const double hue = (std::atan2(e[1], e[0]) + M_PI) / (2 * M_PI) * 179;
            displacement.at<cv::Vec3b>(r, col) = cv::Vec3b(
                cv::saturate_cast<uchar>(hue), 255, cv::saturate_cast<uchar>(255 * len / max_px));
          }
        cv::cvtColor(displacement, displacement, cv::COLOR_HSV2BGR);
      }
    }
    cv::Mat mask(m.size(), CV_8UC3, cv::Scalar(180, 180, 180));
    mask.setTo(cv::Scalar(0, 0, 200), p.canvas_valid == 0);
    char label[96];
    std::snprintf(label, sizeof label, " vs homography, max %.2f px", max_px);
    const std::string labels[per] = {p.name + " canvas->projector", p.name + label,
                                     p.name + " valid"};
    const cv::Mat* images[per] = {&field, &displacement, &mask};
    for (int k = 0; k < per; ++k) {
      cv::Mat t;
      const int h = std::max(1, m.rows * tile_w / std::max(1, m.cols));
      cv::resize(*images[k], t, cv::Size(tile_w, h), 0, 0, cv::INTER_AREA);
      cv::putText(t, labels[k], cv::Point(6, 16), cv::FONT_HERSHEY_SIMPLEX, 0.4,
                  cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
      tiles.push_back(t);
    }
  }
  int tiles_h = 0;
  for (const cv::Mat& t : tiles) tiles_h = std::max(tiles_h, t.rows);
  cv::Mat img(top.rows + tiles_h, top.cols, CV_8UC3, cv::Scalar(24, 24, 24));
  top.copyTo(img(cv::Rect(0, 0, top.cols, top.rows)));
  for (size_t i = 0; i < tiles.size(); ++i)
    tiles[i].copyTo(
        img(cv::Rect(static_cast<int>(i) * tile_w, top.rows, tiles[i].cols, tiles[i].rows)));
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", img, png)) return Internal(path + ": cannot encode the PNG");
  } catch (const cv::Exception& e) {
    return Internal(path + ": cannot encode the PNG: " + OneLine(e));
  }
  return WriteFileAtomic(path,
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

// ---- Command ----

Status WritePatterns(const PatternSet& set, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Unavailable(dir + ": cannot create the folder: " + ec.message());
  const std::vector<std::string> names = set.Names();
  const std::vector<cv::Mat> images = set.Images();
  for (size_t k = 0; k < names.size(); ++k) {
    const std::string p = (std::filesystem::path(dir) / (names[k] + ".png")).string();
    if (!cv::imwrite(p, images[k])) return Unavailable(p + ": cannot write the pattern");
  }
  return OkStatus();
}

Status CanvasCommandOptions::Check() const {
  if (captures.empty())
    return InvalidArgument("--captures: required (with --simulate: where to write them)");
  if (!simulate && camera.empty()) return InvalidArgument("--camera: required with real captures");
  if (projectors < 1 || projectors > 16) return InvalidArgument("--projectors: must be in [1, 16]");
  if (simulate && projectors > 4)
    return InvalidArgument("--projectors: the simulated rig has at most 4");
  PatternSet set;
  set.width = projector_size.width;
  set.height = projector_size.height;
  if (Status s = set.Check(); !s.ok()) return InvalidArgument("--projector-size: " + s.message());
  if (out.empty()) return InvalidArgument("--out: required");
  if (canvas.pixels_per_metre != 0 &&
      !(canvas.pixels_per_metre >= 10 && canvas.pixels_per_metre <= 10000))
    return InvalidArgument("--pixels-per-metre: must be 0 (auto) or in [10, 10000]");
  return OkStatus();
}

Result<CanvasCalibration> RunCanvasCalibration(
    const CanvasCommandOptions& o, const std::function<void(const std::string&)>& progress) {
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  PatternSet set;
  set.width = o.projector_size.width;
  set.height = o.projector_size.height;
  CVBAR_RETURN_IF_ERROR(set.Check());
  if (!o.patterns_out.empty()) {
    CVBAR_RETURN_IF_ERROR(WritePatterns(set, o.patterns_out));
    say("wrote " + std::to_string(set.Names().size()) + " patterns to " + o.patterns_out);
  }
  std::string camera_path = o.camera, camera_name = o.camera_name;
  if (o.simulate) {
    CanvasRigOptions ro;
    ro.camera_width = o.sim_camera_size.width;
    ro.camera_height = o.sim_camera_size.height;
    ro.projector_width = set.width;
    ro.projector_height = set.height;
    ro.projectors = o.projectors;
    CVBAR_RETURN_IF_ERROR(ro.Check());
    say("simulating the projector rig");
    CanvasRig rig(ro);
    std::error_code ec;
    std::filesystem::create_directories(o.captures, ec);
    if (ec) return Unavailable(o.captures + ": cannot create the folder: " + ec.message());
    const std::vector<std::string> names = set.Names();
    const std::vector<cv::Mat> images = set.Images();
    for (int p = 0; p < o.projectors; ++p) {
      say("rendering " + std::to_string(names.size()) + " captures of projector " +
          std::to_string(p));
      for (size_t k = 0; k < names.size(); ++k) {
        const std::string path =
            (std::filesystem::path(o.captures) / CaptureName(p, names[k])).string();
        if (!cv::imwrite(path, rig.Render(p, images[k], 1000 * p + k + 1)))
          return Unavailable(path + ": cannot write the capture");
      }
    }
    if (camera_path.empty()) {
      camera_path = (std::filesystem::path(o.captures) / "camera_rig.yaml").string();
      // A rig file holds at least two cameras: the filming camera first,
      // then the projectors' exact pinholes (the simulation's truth).
      Rig r;
      r.cameras.push_back(rig.camera());
      for (const CameraModel& p : rig.projectors()) r.cameras.push_back(p);
      CVBAR_RETURN_IF_ERROR(SaveRig(r, camera_path));
      camera_name = rig.camera().name;
    }
  }
  Result<Rig> rig = LoadRig(camera_path);
  if (!rig.ok()) return rig.status();
  const CameraModel* camera = nullptr;
  for (const CameraModel& c : rig->cameras)
    if (camera_name.empty() || c.name == camera_name) {
      camera = &c;
      break;
    }
  if (camera == nullptr)
    return InvalidArgument(camera_path + ": no camera named '" + camera_name + "'");
  std::vector<DecodedProjector> decoded;
  std::vector<cv::Size> sizes;
  cv::Mat first_white;
  for (int p = 0; p < o.projectors; ++p) {
    say("decoding projector " + std::to_string(p));
    Result<std::vector<cv::Mat>> caps =
        LoadCaptures(o.captures, p, set, cv::Size(camera->width, camera->height));
    if (!caps.ok()) return caps.status();
    if (first_white.empty())
      first_white = (*caps)[0].clone();
    else
      first_white = cv::max(first_white, (*caps)[0]);
    decoded.push_back(DecodePatterns(*caps, set));
    sizes.push_back(o.projector_size);
  }
  Result<CanvasCalibration> c =
      ComputeCanvasCalibration(*camera, decoded, sizes, o.canvas, progress);
  if (!c.ok()) return c.status();
  if (!o.report.empty())
    CVBAR_RETURN_IF_ERROR(WriteCanvasReport(*c, *camera, first_white, o.report));
  say("writing " + o.out);
  CVBAR_RETURN_IF_ERROR(WriteCanvasCalibration(*c, o.out));
  return c;
}

}  // namespace cvbar
