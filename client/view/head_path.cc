// The orbit head path (head_path.h).
#include "client/view/head_path.h"

#include <cmath>

namespace cvbar {

Eigen::Vector3d OrbitHeadAtFrame(double frame) {
  constexpr double kTwoPi = 6.283185307179586;
  const double theta = kTwoPi * std::fmod(frame, double(kOrbitPeriodFrames)) / kOrbitPeriodFrames;
  return {0.12 * std::sin(theta), 0.04 * std::sin(2 * theta), 0.6 + 0.05 * std::cos(theta)};
}

}  // namespace cvbar
