// The ray-cast camera: one simulated camera's image of a posed scene.
//
// Each pixel's colour comes from rays through an ideal pinhole camera
// (distortion is ignored), integer pixel coordinates being pixel centres:
// pixel (u, v) covers [u-0.5, u+0.5] x [v-0.5, v+0.5], the convention of
// CameraModel::Project. Render() draws, into CV_8UC3 BGR:
//   1. the background: the camera's static room (server/sim/room.h);
//   1b. boards: per-pixel ray-plane intersection in the board outline's
//      projected box, body_supersampling^2 samples per pixel (misses show
//      the room), the squares' grey albedos shaded flat (one normal);
//      bodies and markers below are drawn over it where they are nearer,
//      and their misses and samples hidden by a board show it;
//   2. bodies: per-pixel ray-ellipsoid intersection; a pixel whose four
//      neighbours see the same body is shaded from its centre ray, an edge
//      pixel gets body_supersampling^2 samples (misses show the room);
//      Lambertian + ambient shading, ambient + (1 - ambient) * max(0, n.l),
//      with the light towards light_towards_in_world; kHead bodies get skin,
//      hair, dark glasses and lips;
//   3. markers: per-pixel ray-sphere intersection in each sphere's exact
//      projected bounding box with marker_supersampling^2 samples, depth-tested
//      against every sphere and body, shaded like the bodies;
//   4. occluder cards: rectangles over everything, with exact area coverage
//      at their edges;
//   5. Gaussian blur (blur_sigma_px), the scene's illumination gains, Gaussian
//      sensor noise (noise_sigma grey levels: each row reads a fixed table of
//      Gaussian samples at an offset drawn from (seed, frame index, camera,
//      row)), 8-bit rounding.
//
// Shading moves a ball's centroid towards the light: with the default light a
// saturation-mask centroid (what a hue filter keeps) sits ~0.08 px above the
// projected centre on average, intensity-weighted centroids more; with
// ambient = 1 (flat shading) the coverage centroid is the exact outline centre
// (SphereOutlineCentre) to < 0.01 px. tests/sim/synthetic_rig_test.cc measures
// both.
//
// Determinism: the bytes of an image depend only on (camera, background,
// options, scene, poses, t, frame index). Render() is const and thread-safe
// (its working buffers are per thread).
//
// Cost: most of a frame is the bodies and markers, in their bounding boxes
// only; the figures are in synthetic_rig.h.
//
//   RayCaster camera(rig.cameras[0], /*camera=*/0, CachedRoom(rig.cameras[0], {}), {});
//   cv::Mat image;
//   camera.Render(scene, scene.PosesAt(0.5), 0.5, /*frame_index=*/30, &image);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "server/base/rigid3.h"
#include "server/sim/scene.h"
#include "server/vision/camera.h"

namespace cvbar {

// How a camera renders; SyntheticRigOptions carries the same fields, checks
// their ranges and documents them.
struct RayCastOptions {
  double blur_sigma_px = 0.7;  // 0: none
  double noise_sigma = 2.0;    // grey levels; 0: none
  int marker_supersampling = 4;
  int body_supersampling = 3;
  double ambient = 0.45;
  Eigen::Vector3d light_towards_in_world{0.0, 0.45, -0.9};  // direction to the light, non-zero
  uint64_t seed = 1;                                        // sensor noise
};

// An occluder card as one camera sees it at one instant: the rectangle
// [x0, x1] x [y0, y1] in continuous pixel coordinates.
struct PlacedCard {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  cv::Vec3b colour_bgr;
};

class RayCaster {
 public:
  // `camera` is the index of `model` in its rig (occluders name cameras by
  // index); `background` is the room it sees, CV_8UC3 of the model's size,
  // only ever read (it may be shared, see CachedRoom).
  RayCaster(CameraModel model, int camera, cv::Mat background, RayCastOptions options);

  const CameraModel& model() const { return model_; }
  const cv::Mat& background() const { return background_; }

  // Renders `scene` with prop i at world_from_props[i] (as from
  // scene.PosesAt(t_s)) at scene time t_s (cards, illumination) into *out;
  // frame_index (with options.seed) seeds the noise. *out's buffer is reused
  // when it is CV_8UC3 of the camera's size, else it is reallocated.
  void Render(const SyntheticScene& scene, const std::vector<Rigid3d>& world_from_props, double t_s,
              uint64_t frame_index, cv::Mat* out) const;

  // Per marker of the scene (props in order, each prop's markers in order):
  // whether the ray from the camera centre to the sphere's nearest point
  // reaches it before any body or other marker. False when the centre is not
  // in front of the camera. Cards are not considered (see Cards()).
  std::vector<bool> ClearLinesOfSight(const SyntheticScene& scene,
                                      const std::vector<Rigid3d>& world_from_props) const;

  // The scene's cards active in this camera at t_s. A card that follows a
  // marker is centred on the marker's projected centre, and absent while that
  // centre is not in front of the camera.
  std::vector<PlacedCard> Cards(const SyntheticScene& scene,
                                const std::vector<Rigid3d>& world_from_props, double t_s) const;

 private:
  CameraModel model_;
  int camera_;
  cv::Mat background_;
  RayCastOptions options_;
};

}  // namespace cvbar
