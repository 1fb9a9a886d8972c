// Temporal filtering of one tracked object's pose: less jitter at rest, a
// velocity estimate, and prediction to a later time.
//
// Concept. Each tracked object owns a PoseFilter fed with its measured
// position (metres, world frame) and, for 6-DoF bodies, orientation
// (world_from_object, unit quaternion) at capture time t_ns. Kinds:
//   kNone    passes measurements through; velocity by finite differences.
//   kOneEuro the 1-euro filter (Casiez, Roussel, Vogel, CHI 2012): a
//            first-order low-pass whose cutoff rises with speed,
//              cutoff = min_cutoff_hz + beta * |filtered speed|,
//            so that jitter at rest is cut hard and lag in fast motion stays
//            small. The speed is the raw finite difference low-passed at
//            d_cutoff_hz; it is also the velocity reported.
//   kKalman  a constant-velocity Kalman filter per axis (state p, v): the
//            process noise is white acceleration of spectral density
//            kalman_accel_psd ((m/s^2)^2/Hz), the measurement noise sigma
//            kalman_measurement_sigma_m. It follows constant-velocity motion
//            without steady-state lag. The three axes share one covariance
//            (same model, same noise), so an update costs a 2x2 filter.
// Orientation. Both kOneEuro and kKalman filter the orientation with a
// 1-euro filter on the rotation group (the Kalman filter is position only):
// the angular velocity is the log map of consecutive raw rotations,
// omega = log(q_k * q_{k-1}^-1) / dt (world frame, rad/s), low-passed; the
// orientation moves towards the measurement by slerp with the 1-euro factor.
// The cutoff rises by orientation_beta per rad/s.
// A gap longer than reset_gap_s between measurements restarts the filter at
// the new measurement (velocity zero): stale state is worse than none.
//
// Units: metres, seconds, radians; timestamps int64 ns. Not thread-safe: one
// filter per object, used from the tracking thread.
//
// Example:
//   FilterOptions options;  // 1-euro by default
//   PoseFilter filter(options);
//   Result<FilteredPose> p = filter.Update(t_ns, measured_position, measured_q);
//   Result<FilteredPose> ahead = filter.Predict(t_ns + 20'000'000);  // +20 ms
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <optional>

#include "server/base/status.h"

namespace cvbar {

struct FilterOptions {
  enum Kind : int { kNone, kOneEuro, kKalman };
  Kind kind = kOneEuro;
  // 1-euro on position: cutoff at rest (Hz, > 0), cutoff increase per m/s
  // of speed (Hz s/m, >= 0), cutoff of the speed estimate (Hz, > 0).
  double one_euro_min_cutoff_hz = 1.0;
  double one_euro_beta = 40.0;
  double one_euro_d_cutoff_hz = 1.0;
  // 1-euro on orientation (kOneEuro and kKalman): Hz, Hz s/rad, Hz.
  double orientation_min_cutoff_hz = 1.0;
  double orientation_beta = 2.0;
  double orientation_d_cutoff_hz = 1.0;
  // Kalman: white-acceleration spectral density ((m/s^2)^2/Hz, > 0),
  // measurement sigma (m, > 0), sigma of the initial velocity (m/s, > 0).
  double kalman_accel_psd = 0.1;
  double kalman_measurement_sigma_m = 0.001;
  double kalman_initial_velocity_sigma_mps = 1.0;
  // Restart after a gap longer than this. Seconds, > 0.
  double reset_gap_s = 0.5;
  // Names the first wrong field, e.g. "filter.one_euro_min_cutoff_hz: must be > 0".
  Status Check() const;
};

struct FilteredPose {
  int64_t t_ns = 0;
  Eigen::Vector3d position_in_world = Eigen::Vector3d::Zero();  // metres
  Eigen::Vector3d velocity_in_world = Eigen::Vector3d::Zero();  // m/s
  // Orientation state exists once an orientation was measured.
  bool has_orientation = false;
  Eigen::Quaterniond world_from_object = Eigen::Quaterniond::Identity();
  Eigen::Vector3d angular_velocity_in_world = Eigen::Vector3d::Zero();  // rad/s
};

class PoseFilter {
 public:
  // options.Check() must pass (a bug otherwise: CVBAR_CHECK).
  explicit PoseFilter(const FilterOptions& options);

  // Adds a measurement and returns the filtered state at t_ns. A t_ns not
  // after the previous measurement's is rejected (INVALID_ARGUMENT, state
  // unchanged). Without an orientation the orientation state (if any) is
  // carried forward by its angular velocity.
  Result<FilteredPose> Update(int64_t t_ns, const Eigen::Vector3d& position_in_world,
                              const std::optional<Eigen::Quaterniond>& world_from_object = {});
  // State extrapolated to t_ns at constant (angular) velocity; no limit here
  // (PoseHistory enforces one). FAILED_PRECONDITION before the first Update.
  Result<FilteredPose> Predict(int64_t t_ns) const;
  // Forgets everything; the next Update starts afresh.
  void Reset();

  bool initialized() const { return initialized_; }
  const FilterOptions& options() const { return options_; }

 private:
  void Restart(int64_t t_ns, const Eigen::Vector3d& p, const std::optional<Eigen::Quaterniond>& q);
  void UpdateOrientation(double dt, const Eigen::Quaterniond& q);

  FilterOptions options_;
  bool initialized_ = false;
  int64_t t_ns_ = 0;
  // Position: filtered value, its velocity, the previous raw measurement.
  Eigen::Vector3d x_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d x_raw_ = Eigen::Vector3d::Zero();
  Eigen::Matrix2d P_ = Eigen::Matrix2d::Zero();  // Kalman covariance of (p, v), any axis
  // Orientation: filtered value, angular velocity, previous raw measurement.
  bool has_q_ = false;
  int64_t t_q_ns_ = 0;
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d w_ = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_raw_ = Eigen::Quaterniond::Identity();
};

}  // namespace cvbar
