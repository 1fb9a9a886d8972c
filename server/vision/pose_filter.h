// Temporal filtering of one tracked object's pose: less jitter at rest, no
// lag in motion, velocities good enough to predict to a display time.
//
// Concept. Each tracked object owns a PoseFilter fed with its measured pose
// (world_from_object at capture time t_ns; 3-DoF objects: translation only).
// The filter estimates the pose *at the capture time* of the newest
// measurement, so a renderer that predicts forward from it needs only the
// latency it knows about. Kinds:
//   kKalman  (default) a constant-velocity Kalman filter on position (state
//            p, v per axis) and one on orientation (state q, omega; the
//            error state is the rotation vector in the world frame, so the
//            same 2x2 filter runs on the tangent space). Constant-velocity
//            motion and constant-rate turns are followed without
//            steady-state lag; at rest the gain settles low, which cuts
//            jitter. Process noise is white acceleration of spectral density
//            kalman_accel_psd ((m/s^2)^2/Hz; angular: kalman_angular_accel_psd,
//            (rad/s^2)^2/Hz), scaled up while the normalised innovation says
//            the object manoeuvres (adaptive_gain: NIS averaged over a few
//            frames, scale = NIS / (threshold x its expectation), clamped
//            to [1, max_adaptive_gain]), so a sudden stop or turn is not lagged
//            while a still object keeps the low gain.
//   kOneEuro the 1-euro filter (Casiez, Roussel, Vogel, CHI 2012) on position
//            and, on the rotation group, on orientation: a first-order
//            low-pass whose cutoff rises with speed. It lags by about
//            1 / (2 pi cutoff) in motion; kept for users who prefer it.
//   kNone    passes measurements through; rates by finite differences.
// Rigid bodies. The position filter runs on a point of the body given at
// construction (the marker centroid, filtered_point_in_object): there the
// motion of a turning body is nearly pure rotation, so position and
// orientation filters do not fight each other, and the origin is placed from
// the filtered point and the filtered rotation. The velocity reported is the
// origin's: v_origin = v_point + omega x (origin - point).
// A gap longer than reset_gap_s between measurements restarts the filter at
// the new measurement (rates zero): stale state is worse than none.
// Non-finite state. Should the state or covariance ever become NaN or
// infinite after an update (options far outside their physical ranges --
// the daemon refuses those, server/trackd/parameters.h -- or round-off), the
// filter restarts at that measurement instead of handing NaN to every
// subscriber, counts it (nonfinite_resets()) and logs it once per filter
// (so once per tracked object). A measurement that is itself not finite is
// refused and changes nothing.
//
// Units: metres, seconds, radians; timestamps int64 ns. Not thread-safe: one
// filter per object, used from the tracking thread.
//
//   FilterOptions options;  // Kalman by default
//   PoseFilter filter(options);
//   Result<PoseSample> p = filter.Update(t_ns, measured_world_from_object, /*dof=*/6);
//   Result<PoseSample> ahead = filter.Predict(t_ns + 20'000'000);  // +20 ms
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "server/base/pose.h"
#include "server/base/rigid3.h"
#include "server/base/status.h"

namespace cvbar {

struct FilterOptions {
  enum Kind : int { kNone, kOneEuro, kKalman };
  Kind kind = kKalman;
  // Kalman on position: white-acceleration spectral density ((m/s^2)^2/Hz,
  // > 0), measurement sigma per axis (m, > 0), initial velocity sigma (m/s, > 0).
  // The defaults assume a still model (the manoeuvre adaptation follows real
  // motion) and the per-axis frame-to-frame noise of a triangulated marker at
  // 1.5 m with sub-pixel centroids; set the sigmas to your rig's (a larger
  // true noise than the sigma only makes the adaptation engage sooner: less
  // smoothing, never lag). Chosen by sweeping the figures of
  // tests/vision/filter_lag_bench.cc at 30 Hz (lag-free in motion, jitter at
  // rest more than halved, a dead stop from 0.5 m/s overshoots ~2 mm).
  double kalman_accel_psd = 5e-5;
  double kalman_measurement_sigma_m = 0.0002;
  double kalman_initial_velocity_sigma_mps = 1.0;
  // Kalman on orientation: angular-acceleration spectral density
  // ((rad/s^2)^2/Hz, > 0), measurement sigma per axis (rad, > 0), initial
  // angular velocity sigma (rad/s, > 0).
  double kalman_angular_accel_psd = 0.01;
  double kalman_orientation_sigma_rad = 0.005;
  double kalman_initial_angular_velocity_sigma_rps = 3.0;
  // Manoeuvre adaptation of the Kalman process noise (see above): on/off,
  // the largest scale (>= 1), frames the NIS is averaged over (>= 1), and
  // how many times its expectation the averaged NIS must reach before the
  // noise is scaled (>= 1; 2 keeps noise alone from triggering it).
  bool adaptive_gain = true;
  double max_adaptive_gain = 400.0;
  double adaptive_frames = 2.0;
  double adaptive_threshold = 1.5;
  // 1-euro on position: cutoff at rest (Hz, > 0), cutoff increase per m/s
  // of speed (Hz s/m, >= 0), cutoff of the speed estimate (Hz, > 0).
  double one_euro_min_cutoff_hz = 1.0;
  double one_euro_beta = 40.0;
  double one_euro_d_cutoff_hz = 1.0;
  // 1-euro on orientation: Hz, Hz s/rad, Hz.
  double orientation_min_cutoff_hz = 1.0;
  double orientation_beta = 2.0;
  double orientation_d_cutoff_hz = 1.0;
  // Restart after a gap longer than this. Seconds, > 0.
  double reset_gap_s = 0.5;
  // Names the first wrong field, e.g. "filter.one_euro_min_cutoff_hz: must be > 0".
  Status Check() const;
};

// "none", "one_euro", "kalman": the config file's and SetParameter's names.
const char* FilterKindName(FilterOptions::Kind kind);
// The names above; false (and *kind untouched) for anything else.
bool ParseFilterKind(const std::string& name, FilterOptions::Kind* kind);

class PoseFilter {
 public:
  // options.Check() must pass (a bug otherwise: CVBAR_CHECK).
  // filtered_point_in_object: the body point whose position is filtered (see
  // above); the origin for points and heads without a marker layout. name:
  // the object's, for the log line of a non-finite reset.
  explicit PoseFilter(const FilterOptions& options,
                      const Eigen::Vector3d& filtered_point_in_object = Eigen::Vector3d::Zero(),
                      std::string name = "");

  // Adds a measurement and returns the filtered state at t_ns. dof 6: the
  // rotation is measured; dof 3: only the translation is, and the rotation
  // state (if any) is carried forward by its angular velocity. A t_ns not
  // after the previous measurement's, or a measurement that is not finite,
  // is rejected (INVALID_ARGUMENT, state unchanged). A state that becomes
  // non-finite restarts at this measurement (see above).
  Result<PoseSample> Update(int64_t t_ns, const Rigid3d& world_from_object, int dof);
  // State extrapolated to t_ns at constant (angular) velocity; no limit here
  // (PoseHistory enforces one). FAILED_PRECONDITION before the first Update.
  Result<PoseSample> Predict(int64_t t_ns) const;
  // Forgets everything; the next Update starts afresh.
  void Reset();

  bool initialized() const { return initialized_; }
  const FilterOptions& options() const { return options_; }
  // Restarts because the state became non-finite (see above); 0 normally.
  uint64_t nonfinite_resets() const { return nonfinite_resets_; }

 private:
  // A constant-velocity Kalman filter on a 3-vector whose axes share one
  // model and so one 2x2 covariance.
  struct Cv3 {
    Eigen::Vector3d x = Eigen::Vector3d::Zero();  // value (position, or rotation-vector error)
    Eigen::Vector3d v = Eigen::Vector3d::Zero();  // its rate
    Eigen::Matrix2d P = Eigen::Matrix2d::Zero();  // covariance of (x, v), any axis
    double nis = 3.0;                             // smoothed normalised innovation squared
    void Start(const Eigen::Vector3d& x0, double sigma_x, double sigma_v);
    // Predicts over dt and corrects with the innovation z - x_pred; returns
    // the correction applied to x.
    void Step(double dt, const Eigen::Vector3d& innovation, double accel_psd, double sigma,
              const FilterOptions& o, Eigen::Vector3d* dx);
  };

  void Restart(int64_t t_ns, const Eigen::Vector3d& point, const Rigid3d& pose, int dof);
  void UpdateOrientation(double dt, const Eigen::Quaterniond& measured);
  bool StateFinite() const;  // every estimate and covariance in use

  FilterOptions options_;
  Eigen::Vector3d point_in_object_;
  std::string name_;
  uint64_t nonfinite_resets_ = 0;
  bool initialized_ = false;
  int64_t t_ns_ = 0;
  // Position of the filtered point: value, rate, previous raw measurement.
  Cv3 pos_;
  Eigen::Vector3d p_raw_ = Eigen::Vector3d::Zero();
  // Orientation: estimate, angular velocity (world frame), previous raw.
  bool has_q_ = false;
  int64_t t_q_ns_ = 0;
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Cv3 rot_;  // x unused between steps (error state), v = angular velocity
  Eigen::Quaterniond q_raw_ = Eigen::Quaterniond::Identity();
};

// Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion, and back.
Eigen::Vector3d RotationLog(const Eigen::Quaterniond& q);
Eigen::Quaterniond RotationExp(const Eigen::Vector3d& rotation_vector);

}  // namespace cvbar
