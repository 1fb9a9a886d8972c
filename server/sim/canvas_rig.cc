#include "server/sim/canvas_rig.h"

#include <cassert>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <string>

namespace cvbar {
namespace {

Status Bad(const std::string& field, const std::string& why) {
  return InvalidArgument("canvas rig: " + field + ": " + why);
}

// Bilinear sample of an 8-bit image at continuous pixel (x, y), pixel
// centres at integers; 0 outside.
float Bilinear(const cv::Mat& img, float x, float y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float fx = x - x0, fy = y - y0;
  auto at = [&img](int u, int v) -> float {
    if (u < 0 || v < 0 || u >= img.cols || v >= img.rows) return 0.0f;
    return img.ptr<uchar>(v)[u];
  };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
         fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

// Camera pixel -> ideal ray in the world frame (not normalised).
Eigen::Vector3d RayInWorld(const CameraModel& cam, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d ideal = cam.UndistortPixel(pixel);
  const Eigen::Vector3d ray_in_camera = cam.K.inverse() * Eigen::Vector3d(ideal.x(), ideal.y(), 1);
  return cam.camera_from_world.rotation.conjugate() * ray_in_camera;
}

// Pixel of a world point in a pinhole projector; false when behind it or
// outside its image (whose pixels span [-0.5, size - 0.5]).
bool InProjector(const CameraModel& p, const Eigen::Vector3d& point, Eigen::Vector2d* px) {
  if (!p.Project(point, px)) return false;
  return px->x() >= -0.5 && px->y() >= -0.5 && px->x() <= p.width - 0.5 &&
         px->y() <= p.height - 0.5;
}

}  // namespace

double CanvasSurface::Z(double x) const {
  const double s = 2 * x / width_m;
  return bulge_m * (1 - s * s);
}

bool CanvasSurface::Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                              Eigen::Vector3d* hit) const {
  // o.z + t d.z = c (1 - 4 (o.x + t d.x)^2 / W^2): a t^2 + b t + k = 0.
  const double g = 4 * bulge_m / (width_m * width_m);
  const double a = g * d.x() * d.x(), b = d.z() + 2 * g * o.x() * d.x(),
               k = o.z() - bulge_m + g * o.x() * o.x();
  double t = -1;
  if (std::abs(a) < 1e-15) {
    if (std::abs(b) < 1e-15) return false;
    t = -k / b;
  } else {
    const double disc = b * b - 4 * a * k;
    if (disc < 0) return false;
    const double s = std::sqrt(disc);
    const double t1 = (-b - s) / (2 * a), t2 = (-b + s) / (2 * a);
    const double lo = std::min(t1, t2), hi = std::max(t1, t2);
    t = lo > 0 ? lo : hi;
  }
  if (!(t > 0)) return false;
  *hit = o + t * d;
  return std::abs(hit->x()) <= width_m / 2 && std::abs(hit->y()) <= height_m / 2;
}

Status CanvasRigOptions::Check() const {
  if (!(canvas.width_m > 0.1 && canvas.width_m <= 20))
    return Bad("width_m", "must be in (0.1, 20]");
  if (!(canvas.height_m > 0.1 && canvas.height_m <= 20))
    return Bad("height_m", "must be in (0.1, 20]");
  if (!(std::abs(canvas.bulge_m) <= 0.1)) return Bad("bulge_m", "must be in [-0.1, 0.1]");
  if (camera_width < 64 || camera_width > 8192 || camera_height < 48 || camera_height > 8192)
    return Bad("camera size", "must be in [64, 8192] x [48, 8192]");
  if (projector_width < 64 || projector_width > 8192 || projector_height < 48 ||
      projector_height > 8192)
    return Bad("projector size", "must be in [64, 8192] x [48, 8192]");
  if (projectors < 1 || projectors > 4) return Bad("projectors", "must be in [1, 4]");
  if (supersample < 1 || supersample > 4) return Bad("supersample", "must be in [1, 4]");
  if (!(blur_sigma_px >= 0 && blur_sigma_px <= 5)) return Bad("blur_sigma_px", "must be in [0, 5]");
  if (!(noise_sigma >= 0 && noise_sigma <= 20)) return Bad("noise_sigma", "must be in [0, 20]");
  if (!(gain > 0 && gain + ambient <= 255 && ambient >= 0))
    return Bad("gain, ambient", "need gain > 0, ambient >= 0, gain + ambient <= 255");
  return OkStatus();
}

CanvasRig::CanvasRig(const CanvasRigOptions& options) : options_(options) {
  assert(options_.Check().ok());
  const CanvasSurface& canvas = options_.canvas;
  // Camera: 2.6 m away per 2 m of canvas width, off-centre and tilted (looks
  // at the centre from right of and below it), with barrel distortion.
  const double scale = canvas.width_m / 2.0;
  const double cam_focal = 1150.0 * options_.camera_width / 1280.0;
  camera_ = LookAtCamera("canvas_camera", options_.camera_width, options_.camera_height, cam_focal,
                         scale * Eigen::Vector3d(0.25, -0.15, 2.6), Eigen::Vector3d(0.02, 0.01, 0));
  camera_.distortion << -0.12, 0.05, 0.0004, -0.0003, 0.0;
  camera_.K(0, 2) += 0.013 * options_.camera_width;
  camera_.K(1, 2) -= 0.011 * options_.camera_height;

  // Projectors: side by side at 2.2 m, aimed inwards so that they overlap
  // over most of the canvas; each with its own focal length, principal point
  // and roll.
  const int n = options_.projectors;
  for (int i = 0; i < n; ++i) {
    const double f = n == 1 ? 0.0 : (i / static_cast<double>(n - 1)) * 2 - 1;  // -1 .. 1
    const double focal = (1400.0 + 35.0 * i) * options_.projector_width / 1024.0;
    const Eigen::Vector3d centre = scale * Eigen::Vector3d(0.35 * f, 0.05 - 0.08 * i, 2.2);
    const Eigen::Vector3d target = scale * Eigen::Vector3d(0.12 * f, 0.02 * i, 0);
    const double roll = (i % 2 ? -1.5 : 1.2) * M_PI / 180.0;
    const Eigen::Vector3d up(std::sin(roll), std::cos(roll), 0);
    CameraModel p = LookAtCamera("p" + std::to_string(i), options_.projector_width,
                                 options_.projector_height, focal, centre, target, up);
    p.K(1, 1) = focal * (1.0 + 0.004 * i);  // not quite square pixels
    p.K(0, 2) += (0.01 - 0.02 * i) * options_.projector_width;
    p.K(1, 2) += (0.02 + 0.01 * i) * options_.projector_height;
    projectors_.push_back(p);
  }

  // Precompute every sample's hit, radiance factor and projector pixels.
  const int s = options_.supersample;
  const int ws = camera_.width * s, hs = camera_.height * s;
  const size_t count = static_cast<size_t>(ws) * hs;
  radiance_.assign(count, 0.0f);
  sample_in_projector_.assign(
      n, std::vector<cv::Point2f>(count, cv::Point2f(std::numeric_limits<float>::quiet_NaN(), 0)));
  const Eigen::Vector3d origin = camera_.CentreInWorld();
  for (int y = 0; y < hs; ++y) {
    const double v = (y + 0.5) / s - 0.5;
    for (int x = 0; x < ws; ++x) {
      const double u = (x + 0.5) / s - 0.5;
      Eigen::Vector3d hit;
      if (!canvas.Intersect(origin, RayInWorld(camera_, {u, v}), &hit)) continue;
      const size_t k = static_cast<size_t>(y) * ws + x;
      // A gently varying albedo (the pattern decoding must not depend on it).
      const double albedo = 0.85 + 0.08 * std::sin(3.1 * hit.x()) * std::cos(2.3 * hit.y());
      radiance_[k] = static_cast<float>(albedo * options_.gain / 255.0);
      for (int i = 0; i < n; ++i) {
        Eigen::Vector2d px;
        if (InProjector(projectors_[i], hit, &px))
          sample_in_projector_[i][k] =
              cv::Point2f(static_cast<float>(px.x()), static_cast<float>(px.y()));
      }
    }
  }
}

cv::Mat CanvasRig::Render(const std::vector<cv::Mat>& patterns, uint64_t seed) const {
  assert(patterns.size() == projectors_.size());
  const int s = options_.supersample, w = camera_.width, h = camera_.height, ws = w * s;
  for (size_t i = 0; i < patterns.size(); ++i)
    assert(patterns[i].empty() ||
           (patterns[i].type() == CV_8UC1 && patterns[i].cols == projectors_[i].width &&
            patterns[i].rows == projectors_[i].height));
  cv::Mat grey(h, w, CV_32F);
  const float inv_n = 1.0f / (s * s), ambient = static_cast<float>(options_.ambient);
  for (int v = 0; v < h; ++v) {
    float* row = grey.ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      float sum = 0;
      for (int sy = 0; sy < s; ++sy) {
        const size_t base = static_cast<size_t>(v * s + sy) * ws + static_cast<size_t>(u) * s;
        for (int sx = 0; sx < s; ++sx) {
          const size_t k = base + sx;
          const float r = radiance_[k];
          if (r == 0.0f) continue;
          float light = 0;
          for (size_t i = 0; i < patterns.size(); ++i) {
            if (patterns[i].empty()) continue;
            const cv::Point2f& p = sample_in_projector_[i][k];
            if (std::isnan(p.x)) continue;
            light += Bilinear(patterns[i], p.x, p.y);
          }
          sum += r * light;
        }
      }
      row[u] = sum * inv_n + ambient;
    }
  }
  if (options_.blur_sigma_px > 0)
    cv::GaussianBlur(grey, grey, cv::Size(0, 0), options_.blur_sigma_px, options_.blur_sigma_px,
                     cv::BORDER_REPLICATE);
  if (options_.noise_sigma > 0) {
    cv::Mat noise(h, w, CV_32F);
    cv::RNG rng(seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, options_.noise_sigma);
    grey += noise;
  }
  cv::Mat out;
  grey.convertTo(out, CV_8U);  // rounds and saturates
  return out;
}

cv::Mat CanvasRig::Render(int projector, const cv::Mat& pattern, uint64_t seed) const {
  std::vector<cv::Mat> patterns(projectors_.size());
  patterns[projector] = pattern;
  return Render(patterns, seed);
}

bool CanvasRig::ProjectorPixelAt(int projector, const Eigen::Vector2d& point_on_plane,
                                 Eigen::Vector2d* pixel) const {
  const Eigen::Vector3d origin = camera_.CentreInWorld();
  const Eigen::Vector3d dir = Eigen::Vector3d(point_on_plane.x(), point_on_plane.y(), 0) - origin;
  Eigen::Vector3d hit;
  if (!options_.canvas.Intersect(origin, dir, &hit)) return false;
  return InProjector(projectors_[projector], hit, pixel);
}

bool CanvasRig::ProjectorPixelAtSurface(int projector, const Eigen::Vector2d& xy,
                                        Eigen::Vector2d* pixel) const {
  const CanvasSurface& c = options_.canvas;
  if (std::abs(xy.x()) > c.width_m / 2 || std::abs(xy.y()) > c.height_m / 2) return false;
  return InProjector(projectors_[projector], Eigen::Vector3d(xy.x(), xy.y(), c.Z(xy.x())), pixel);
}

bool CanvasRig::PlanePointOfProjectorPixel(int projector, const Eigen::Vector2d& pixel,
                                           Eigen::Vector2d* point_on_plane) const {
  const CameraModel& p = projectors_[projector];
  Eigen::Vector3d hit;
  if (!options_.canvas.Intersect(p.CentreInWorld(), RayInWorld(p, pixel), &hit)) return false;
  // The camera's line of sight through the hit, met with z = 0.
  const Eigen::Vector3d o = camera_.CentreInWorld(), d = hit - o;
  if (std::abs(d.z()) < 1e-12) return false;
  const double t = -o.z() / d.z();
  *point_on_plane = (o + t * d).head<2>();
  return true;
}

}  // namespace cvbar
