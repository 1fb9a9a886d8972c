// A simulated projector rig for canvas calibration, with exact ground truth.
//
// The canvas frame is the world frame (ARCHITECTURE.md): origin at the canvas
// centre, x right, y up, z towards the viewer, metres. The canvas is W x H
// metres and slightly curved, a cylindrical bulge towards the viewer:
//   z(x) = bulge_m * (1 - (2x / W)^2),   |x| <= W/2, |y| <= H/2.
// N projectors (pinhole CameraModels: K, pose projector_from_world, no
// distortion) throw full-screen patterns onto it; one camera with lens
// distortion films it, tilted with respect to the canvas (not square on).
//
// Rendering is supersampled ray casting: each camera sample's ray (the
// distortion inverted once, at construction) hits the curved canvas; the hit
// is projected into every projector and its pattern sampled bilinearly (pixel
// centres at integer coordinates); the camera sees the sum of the
// projectors' light times the canvas albedo, plus ambient; then Gaussian blur
// and seeded noise. The geometry is precomputed, so a render costs one
// bilinear lookup per sample and projector: a pure function of (rig,
// patterns, seed).
//
// Ground truth is "as seen from the camera": a point (x, y) of the plane
// z = 0 stands for the canvas point the camera sees in its direction (the
// single-camera assumption of the calibration, correct for a viewer at the
// camera). ProjectorPixelAt gives the projector pixel that lands there.
//
//   CanvasRig rig(CanvasRigOptions{});
//   cv::Mat image = rig.Render(0, pattern, /*seed=*/1);  // projector 0 only
//   Eigen::Vector2d uv;
//   bool lit = rig.ProjectorPixelAt(0, {0.1, 0.2}, &uv);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

struct CanvasSurface {
  double width_m = 2.0, height_m = 1.5;
  double bulge_m = 0.01;  // z at x = 0; 0: flat

  double Z(double x) const;
  // First hit (t > 0) of origin + t * dir with the surface inside the canvas
  // bounds; false when the ray misses.
  bool Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                 Eigen::Vector3d* hit) const;
};

struct CanvasRigOptions {
  CanvasSurface canvas;
  int camera_width = 1280, camera_height = 960;
  int projector_width = 1024, projector_height = 768;
  int projectors = 2;   // [1, 4], side by side with overlap
  int supersample = 2;  // per axis, [1, 4]
  double blur_sigma_px = 0.8;
  double noise_sigma = 1.5;  // grey levels
  double gain = 200;         // camera grey level of full white on albedo 1
  double ambient = 8;        // grey levels, everywhere
  // kInvalidArgument naming the field.
  Status Check() const;
};

class CanvasRig {
 public:
  // options must pass Check() (asserted). Geometry: camera at about 2.6 m,
  // off-centre and tilted; projectors at 2.2 m, each with its own K (focal,
  // principal point) and a small roll; the geometry scales with the sizes.
  explicit CanvasRig(const CanvasRigOptions& options);

  const CameraModel& camera() const { return camera_; }
  const std::vector<CameraModel>& projectors() const { return projectors_; }
  const CanvasSurface& canvas() const { return options_.canvas; }
  const CanvasRigOptions& options() const { return options_; }

  // The camera image (CV_8UC1) with patterns[i] (CV_8UC1 at projector i's
  // size, or empty: black) on each projector. Sizes asserted.
  cv::Mat Render(const std::vector<cv::Mat>& patterns, uint64_t seed) const;
  // Only `projector` lit with `pattern`.
  cv::Mat Render(int projector, const cv::Mat& pattern, uint64_t seed) const;

  // Truth: the continuous projector pixel lighting the canvas point seen
  // from the camera through (x, y, 0); false when that point is off the
  // canvas or outside the projector's image.
  bool ProjectorPixelAt(int projector, const Eigen::Vector2d& point_on_plane,
                        Eigen::Vector2d* pixel) const;
  // Truth without the single-camera assumption: the projector pixel lighting
  // the surface point (x, y, z(x)) itself; false as above. It differs from
  // ProjectorPixelAt by the bulge's parallax from the camera.
  bool ProjectorPixelAtSurface(int projector, const Eigen::Vector2d& xy,
                               Eigen::Vector2d* pixel) const;
  // Truth: where projector pixel (u, v) lands, as the plane point (z = 0)
  // seen from the camera; false when it misses the canvas.
  bool PlanePointOfProjectorPixel(int projector, const Eigen::Vector2d& pixel,
                                  Eigen::Vector2d* point_on_plane) const;

 private:
  CanvasRigOptions options_;
  CameraModel camera_;
  std::vector<CameraModel> projectors_;
  // Per camera sample (row-major over the supersampled image): albedo x
  // gain (0 where the ray misses the canvas) and, per projector, the
  // projector pixel of the hit (x = NaN when outside its image).
  std::vector<float> radiance_;
  std::vector<std::vector<cv::Point2f>> sample_in_projector_;
};

}  // namespace cvbar
