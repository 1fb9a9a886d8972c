#include "server/vision/pose_filter.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

namespace {

// Smoothing factor of a first-order low-pass with cutoff fc sampled at dt.
double Alpha(double cutoff_hz, double dt) {
  const double r = 2.0 * M_PI * cutoff_hz * dt;
  return r / (r + 1.0);
}

}  // namespace

const char* FilterKindName(FilterOptions::Kind kind) {
  switch (kind) {
    case FilterOptions::kNone:
      return "none";
    case FilterOptions::kOneEuro:
      return "one_euro";
    case FilterOptions::kKalman:
      return "kalman";
  }
  return "?";
}

bool ParseFilterKind(const std::string& name, FilterOptions::Kind* kind) {
  for (FilterOptions::Kind k :
       {FilterOptions::kNone, FilterOptions::kOneEuro, FilterOptions::kKalman}) {
    if (name == FilterKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

Eigen::Vector3d RotationLog(const Eigen::Quaterniond& q) {
  const double s = q.vec().norm();
  const double sign = q.w() < 0 ? -1.0 : 1.0;  // q and -q are the same rotation
  if (s < 1e-12) return 2.0 * sign * q.vec();
  return (sign * 2.0 * std::atan2(s, std::abs(q.w())) / s) * q.vec();
}

Eigen::Quaterniond RotationExp(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-12)
    return Eigen::Quaterniond(1.0, 0.5 * r.x(), 0.5 * r.y(), 0.5 * r.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle));
}

Status FilterOptions::Check() const {
  if (kind != kNone && kind != kOneEuro && kind != kKalman) {
    return InvalidArgument("filter.kind: must be none, one_euro or kalman");
  }
  auto positive = [](double v, const char* name) {
    return v > 0 ? OkStatus() : InvalidArgument(std::string("filter.") + name + ": must be > 0");
  };
  CVBAR_RETURN_IF_ERROR(positive(kalman_accel_psd, "kalman_accel_psd"));
  CVBAR_RETURN_IF_ERROR(positive(kalman_measurement_sigma_m, "kalman_measurement_sigma_m"));
  CVBAR_RETURN_IF_ERROR(
      positive(kalman_initial_velocity_sigma_mps, "kalman_initial_velocity_sigma_mps"));
  CVBAR_RETURN_IF_ERROR(positive(kalman_angular_accel_psd, "kalman_angular_accel_psd"));
  CVBAR_RETURN_IF_ERROR(positive(kalman_orientation_sigma_rad, "kalman_orientation_sigma_rad"));
  CVBAR_RETURN_IF_ERROR(positive(kalman_initial_angular_velocity_sigma_rps,
                                 "kalman_initial_angular_velocity_sigma_rps"));
  if (!(max_adaptive_gain >= 1)) return InvalidArgument("filter.max_adaptive_gain: must be >= 1");
  if (!(adaptive_frames >= 1)) return InvalidArgument("filter.adaptive_frames: must be >= 1");
  if (!(adaptive_threshold >= 1)) return InvalidArgument("filter.adaptive_threshold: must be >= 1");
  CVBAR_RETURN_IF_ERROR(positive(one_euro_min_cutoff_hz, "one_euro_min_cutoff_hz"));
  if (!(one_euro_beta >= 0)) return InvalidArgument("filter.one_euro_beta: must be >= 0");
  CVBAR_RETURN_IF_ERROR(positive(one_euro_d_cutoff_hz, "one_euro_d_cutoff_hz"));
  CVBAR_RETURN_IF_ERROR(positive(orientation_min_cutoff_hz, "orientation_min_cutoff_hz"));
  if (!(orientation_beta >= 0)) return InvalidArgument("filter.orientation_beta: must be >= 0");
  CVBAR_RETURN_IF_ERROR(positive(orientation_d_cutoff_hz, "orientation_d_cutoff_hz"));
  CVBAR_RETURN_IF_ERROR(positive(reset_gap_s, "reset_gap_s"));
  return OkStatus();
}

void PoseFilter::Cv3::Start(const Eigen::Vector3d& x0, double sigma_x, double sigma_v) {
  x = x0;
  v.setZero();
  P << sigma_x * sigma_x, 0, 0, sigma_v * sigma_v;
  nis = 3.0;
}

void PoseFilter::Cv3::Step(double dt, const Eigen::Vector3d& innovation, double accel_psd,
                           double sigma, const FilterOptions& o, Eigen::Vector3d* dx) {
  // Predict: F = [1 dt; 0 1], Q = q [dt^3/3 dt^2/2; dt^2/2 dt].
  Eigen::Matrix2d F;
  F << 1, dt, 0, 1;
  Eigen::Matrix2d Q;
  Q << dt * dt * dt / 3, dt * dt / 2, dt * dt / 2, dt;
  Q *= accel_psd;
  const Eigen::Matrix2d FPF = F * P * F.transpose();
  Eigen::Matrix2d P_pred = FPF + Q;
  const double r2 = sigma * sigma;
  if (o.adaptive_gain) {
    // Normalised innovation squared against the unscaled model: about 3 (its
    // chi-square expectation) while the motion fits, far above in a manoeuvre.
    const double nis_now = innovation.squaredNorm() / (P_pred(0, 0) + r2);
    nis += (nis_now - nis) / o.adaptive_frames;
    const double scale = std::clamp(nis / (3.0 * o.adaptive_threshold), 1.0, o.max_adaptive_gain);
    P_pred = FPF + scale * Q;
  }
  // Update with H = [1 0].
  const double S = P_pred(0, 0) + r2;
  const Eigen::Vector2d K = P_pred.col(0) / S;
  *dx = K[0] * innovation;
  x += v * dt + *dx;
  v += K[1] * innovation;
  // P = (I - K H) P, symmetrised against round-off.
  const Eigen::Matrix2d I_KH = Eigen::Matrix2d::Identity() - K * Eigen::RowVector2d(1, 0);
  P = I_KH * P_pred;
  P = 0.5 * (P + P.transpose()).eval();
}

PoseFilter::PoseFilter(const FilterOptions& options,
                       const Eigen::Vector3d& filtered_point_in_object, std::string name)
    : options_(options), point_in_object_(filtered_point_in_object), name_(std::move(name)) {
  CVBAR_CHECK(options_.Check().ok());
}

bool PoseFilter::StateFinite() const {
  if (!pos_.x.allFinite() || !pos_.v.allFinite() || !pos_.P.allFinite()) return false;
  return !has_q_ || (q_.coeffs().allFinite() && rot_.v.allFinite() && rot_.P.allFinite());
}

void PoseFilter::Reset() {
  initialized_ = false;
  has_q_ = false;
}

void PoseFilter::Restart(int64_t t_ns, const Eigen::Vector3d& point, const Rigid3d& pose, int dof) {
  initialized_ = true;
  t_ns_ = t_ns;
  pos_.Start(point, options_.kalman_measurement_sigma_m,
             options_.kalman_initial_velocity_sigma_mps);
  p_raw_ = point;
  has_q_ = dof == 6;
  if (has_q_) {
    t_q_ns_ = t_ns;
    q_ = q_raw_ = pose.rotation.normalized();
    rot_.Start(Eigen::Vector3d::Zero(), options_.kalman_orientation_sigma_rad,
               options_.kalman_initial_angular_velocity_sigma_rps);
  }
}

void PoseFilter::UpdateOrientation(double dt, const Eigen::Quaterniond& measured) {
  Eigen::Quaterniond q = measured.normalized();
  if (q.dot(q_raw_) < 0) q.coeffs() = -q.coeffs();  // stay in one hemisphere
  Eigen::Vector3d& w = rot_.v;
  switch (options_.kind) {
    case FilterOptions::kNone:
      w = RotationLog(q * q_raw_.conjugate()) / dt;
      q_ = q;
      break;
    case FilterOptions::kOneEuro: {
      const Eigen::Vector3d w_raw = RotationLog(q * q_raw_.conjugate()) / dt;
      w += Alpha(options_.orientation_d_cutoff_hz, dt) * (w_raw - w);
      const double cutoff =
          options_.orientation_min_cutoff_hz + options_.orientation_beta * w.norm();
      q_ = q_.slerp(Alpha(cutoff, dt), q).normalized();
      break;
    }
    case FilterOptions::kKalman: {
      // Error state: the rotation vector from the prediction to the truth,
      // world frame. The prediction turns q_ at the angular velocity.
      const Eigen::Quaterniond q_pred = (RotationExp(w * dt) * q_).normalized();
      const Eigen::Vector3d innovation = RotationLog(q * q_pred.conjugate());
      rot_.x.setZero();
      Eigen::Vector3d dx;
      rot_.Step(dt, innovation, options_.kalman_angular_accel_psd,
                options_.kalman_orientation_sigma_rad, options_, &dx);
      q_ = (RotationExp(dx) * q_pred).normalized();
      break;
    }
  }
  q_raw_ = q;
}

Result<PoseSample> PoseFilter::Update(int64_t t_ns, const Rigid3d& world_from_object, int dof) {
  if (initialized_ && t_ns <= t_ns_) {
    return InvalidArgument("filter: measurement at " + std::to_string(t_ns) +
                           " ns is not after the previous one at " + std::to_string(t_ns_) + " ns");
  }
  if (!world_from_object.translation.allFinite() ||
      (dof == 6 && !world_from_object.rotation.coeffs().allFinite()))
    return InvalidArgument("filter: measurement at " + std::to_string(t_ns) + " ns is not finite");
  // The measured position of the filtered point; without a measured
  // rotation, placed with the rotation the filter believes.
  const Eigen::Quaterniond& R = dof == 6 ? world_from_object.rotation : q_;
  const Eigen::Vector3d z = world_from_object.translation +
                            (dof == 6 || has_q_ ? R * point_in_object_ : Eigen::Vector3d::Zero());
  if (!initialized_ || NsToSeconds(t_ns - t_ns_) > options_.reset_gap_s) {
    Restart(t_ns, z, world_from_object, dof);
    return Predict(t_ns);
  }
  const double dt = NsToSeconds(t_ns - t_ns_);
  switch (options_.kind) {
    case FilterOptions::kNone:
      pos_.v = (z - p_raw_) / dt;
      pos_.x = z;
      break;
    case FilterOptions::kOneEuro: {
      const Eigen::Vector3d dz = (z - p_raw_) / dt;
      pos_.v += Alpha(options_.one_euro_d_cutoff_hz, dt) * (dz - pos_.v);
      const double cutoff =
          options_.one_euro_min_cutoff_hz + options_.one_euro_beta * pos_.v.norm();
      pos_.x += Alpha(cutoff, dt) * (z - pos_.x);
      break;
    }
    case FilterOptions::kKalman: {
      Eigen::Vector3d dx;
      pos_.Step(dt, z - (pos_.x + pos_.v * dt), options_.kalman_accel_psd,
                options_.kalman_measurement_sigma_m, options_, &dx);
      break;
    }
  }
  p_raw_ = z;
  t_ns_ = t_ns;
  if (dof == 6) {
    if (!has_q_) {
      has_q_ = true;
      q_ = q_raw_ = world_from_object.rotation.normalized();
      rot_.Start(Eigen::Vector3d::Zero(), options_.kalman_orientation_sigma_rad,
                 options_.kalman_initial_angular_velocity_sigma_rps);
    } else {
      UpdateOrientation(NsToSeconds(t_ns - t_q_ns_), world_from_object.rotation);
    }
    t_q_ns_ = t_ns;
  }
  if (!StateFinite()) {
    // Start again from this (finite) measurement rather than publish NaN.
    if (nonfinite_resets_++ == 0)
      CVBAR_LOG(kWarn, "vision",
                "pose filter%s%s: state became non-finite; restarted at the measurement (logged "
                "once; check the filter options)",
                name_.empty() ? "" : " of ", name_.c_str());
    // Placed with the measured rotation only (the believed one may be NaN).
    const Eigen::Vector3d z0 =
        world_from_object.translation +
        (dof == 6 ? world_from_object.rotation * point_in_object_ : Eigen::Vector3d::Zero());
    Restart(t_ns, z0, world_from_object, dof);
  }
  return Predict(t_ns);
}

Result<PoseSample> PoseFilter::Predict(int64_t t_ns) const {
  if (!initialized_) return FailedPrecondition("filter: no measurement yet");
  PoseSample out;
  out.t_ns = t_ns;
  const Eigen::Vector3d point = pos_.x + pos_.v * NsToSeconds(t_ns - t_ns_);
  out.dof = has_q_ ? 6 : 3;
  out.velocity_in_world = pos_.v;
  if (has_q_) {
    const Eigen::Vector3d& w = rot_.v;
    out.world_from_object.rotation =
        (RotationExp(w * NsToSeconds(t_ns - t_q_ns_)) * q_).normalized();
    out.angular_velocity_in_world = w;
    const Eigen::Vector3d lever = out.world_from_object.rotation * point_in_object_;
    out.world_from_object.translation = point - lever;
    out.velocity_in_world = pos_.v - w.cross(lever);
  } else {
    out.world_from_object.translation = point;
  }
  return out;
}

}  // namespace cvbar
