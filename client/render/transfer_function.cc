#include "client/render/transfer_function.h"

#include <algorithm>
#include <cmath>

namespace cvbar {

TransferFunction::TransferFunction() { entries_.fill(Eigen::Vector4f::Zero()); }

TransferFunction TransferFunction::FromPoints(const std::vector<Point>& points) {
  CVBAR_CHECK(!points.empty());
  for (size_t i = 1; i < points.size(); ++i) CVBAR_CHECK(points[i - 1].value <= points[i].value);
  TransferFunction tf;
  for (int e = 0; e < kEntries; ++e) {
    const double x = e / double(kEntries - 1);
    if (x <= points.front().value) {
      tf.entries_[e] = points.front().rgba;
    } else if (x >= points.back().value) {
      tf.entries_[e] = points.back().rgba;
    } else {
      size_t k = 1;
      while (points[k].value < x) ++k;
      const Point& a = points[k - 1];
      const Point& b = points[k];
      const double span = b.value - a.value;
      const float t = span > 0 ? static_cast<float>((x - a.value) / span) : 1.0f;
      tf.entries_[e] = a.rgba + t * (b.rgba - a.rgba);
    }
  }
  return tf;
}

TransferFunction TransferFunction::MriHead() {
  // Colin27 (T1): air and noise < 0.1, CSF/bone/skin 0.1-0.27, grey matter
  // around 0.33, white matter around 0.44, scalp fat and vessels above 0.5.
  return FromPoints({
      {0.00, {0.00f, 0.00f, 0.00f, 0.000f}},
      {0.10, {0.00f, 0.00f, 0.00f, 0.000f}},
      {0.14, {0.55f, 0.35f, 0.28f, 0.003f}},  // skin, muscle, soft tissue: faint
      {0.25, {0.65f, 0.42f, 0.35f, 0.006f}},
      {0.30, {0.85f, 0.50f, 0.50f, 0.015f}},  // grey matter
      {0.36, {0.95f, 0.62f, 0.60f, 0.030f}},
      {0.42, {1.00f, 0.92f, 0.85f, 0.100f}},  // white matter: bright, dense
      {0.46, {1.00f, 0.97f, 0.92f, 0.150f}},
      {0.50, {0.90f, 0.80f, 0.60f, 0.010f}},  // fat, vessels: faint again
      {1.00, {0.90f, 0.85f, 0.70f, 0.010f}},
  });
}

TransferFunction TransferFunction::ForStep(double step_voxels) const {
  CVBAR_CHECK(step_voxels > 0);
  TransferFunction tf = *this;
  for (auto& e : tf.entries_) {
    const double a = std::clamp<double>(e.w(), 0.0, 1.0);
    e.w() = static_cast<float>(1.0 - std::pow(1.0 - a, step_voxels));
  }
  return tf;
}

float TransferFunction::MaxAlpha(int lo, int hi) const {
  CVBAR_CHECK(0 <= lo && lo <= hi && hi < kEntries);
  float m = 0;
  for (int i = lo; i <= hi; ++i) m = std::max(m, entries_[i].w());
  return m;
}

}  // namespace cvbar
