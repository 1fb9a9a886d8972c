// Repeatable head paths in front of the canvas, as functions of time, for the
// renderer's `--head-path orbit` (client/render/render_app.h,
// OrbitHeadPosition) and for benchmarks that move a viewer along the same
// path at a chosen speed (tests/view/late_correction_bench.cc).
//
// The orbit: a horizontal figure of eight about (0, 0, 0.6) m in the canvas
// frame, 0.24 m wide, 0.08 m high, 0.1 m deep, one period every
// kOrbitPeriodFrames frames. `frame` is real-valued so a path can be
// sampled between frames; at an integer frame it is the renderer's orbit
// bit for bit.
//
//   const Eigen::Vector3d head = OrbitHeadAtFrame(60.5);  // between frames 60 and 61
#pragma once

#include <Eigen/Core>

namespace cvbar {

inline constexpr int kOrbitPeriodFrames = 240;

// (0.12 sin th, 0.04 sin 2 th, 0.6 + 0.05 cos th), th = 2 pi frame / 240,
// metres; periodic in frame (period kOrbitPeriodFrames).
Eigen::Vector3d OrbitHeadAtFrame(double frame);

}  // namespace cvbar
