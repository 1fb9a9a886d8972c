#include "server/vision/pose_filter.h"

#include <cmath>
#include <string>

#include "server/base/clock.h"

namespace cvbar {

namespace {

// Smoothing factor of a first-order low-pass with cutoff fc sampled at dt.
double Alpha(double cutoff_hz, double dt) {
  const double r = 2.0 * M_PI * cutoff_hz * dt;
  return r / (r + 1.0);
}

// Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion.
Eigen::Vector3d Log(const Eigen::Quaterniond& q) {
  const double s = q.vec().norm();
  const double sign = q.w() < 0 ? -1.0 : 1.0;  // q and -q are the same rotation
  if (s < 1e-12) return 2.0 * sign * q.vec();
  return (sign * 2.0 * std::atan2(s, std::abs(q.w())) / s) * q.vec();
}

Eigen::Quaterniond Exp(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-12)
    return Eigen::Quaterniond(1.0, 0.5 * r.x(), 0.5 * r.y(), 0.5 * r.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle));
}

}  // namespace

Status FilterOptions::Check() const {
  if (kind != kNone && kind != kOneEuro && kind != kKalman) {
    return InvalidArgument("filter.kind: must be none, one_euro or kalman");
  }
  auto positive = [](double v, const char* name) {
    return v > 0 ? OkStatus() : InvalidArgument(std::string("filter.") + name + ": must be > 0");
  };
  CVBAR_RETURN_IF_ERROR(positive(one_euro_min_cutoff_hz, "one_euro_min_cutoff_hz"));
  if (!(one_euro_beta >= 0)) return InvalidArgument("filter.one_euro_beta: must be >= 0");
  CVBAR_RETURN_IF_ERROR(positive(one_euro_d_cutoff_hz, "one_euro_d_cutoff_hz"));
  CVBAR_RETURN_IF_ERROR(positive(orientation_min_cutoff_hz, "orientation_min_cutoff_hz"));
  if (!(orientation_beta >= 0)) return InvalidArgument("filter.orientation_beta: must be >= 0");
  CVBAR_RETURN_IF_ERROR(positive(orientation_d_cutoff_hz, "orientation_d_cutoff_hz"));
  CVBAR_RETURN_IF_ERROR(positive(kalman_accel_psd, "kalman_accel_psd"));
  CVBAR_RETURN_IF_ERROR(positive(kalman_measurement_sigma_m, "kalman_measurement_sigma_m"));
  CVBAR_RETURN_IF_ERROR(
      positive(kalman_initial_velocity_sigma_mps, "kalman_initial_velocity_sigma_mps"));
  CVBAR_RETURN_IF_ERROR(positive(reset_gap_s, "reset_gap_s"));
  return OkStatus();
}

PoseFilter::PoseFilter(const FilterOptions& options) : options_(options) {
  CVBAR_CHECK(options_.Check().ok());
}

void PoseFilter::Reset() {
  initialized_ = false;
  has_q_ = false;
}

void PoseFilter::Restart(int64_t t_ns, const Eigen::Vector3d& p,
                         const std::optional<Eigen::Quaterniond>& q) {
  initialized_ = true;
  t_ns_ = t_ns;
  x_ = x_raw_ = p;
  v_.setZero();
  const double r = options_.kalman_measurement_sigma_m;
  const double s = options_.kalman_initial_velocity_sigma_mps;
  P_ << r * r, 0, 0, s * s;
  has_q_ = q.has_value();
  if (has_q_) {
    t_q_ns_ = t_ns;
    q_ = q_raw_ = q->normalized();
    w_.setZero();
  }
}

void PoseFilter::UpdateOrientation(double dt, const Eigen::Quaterniond& measured) {
  Eigen::Quaterniond q = measured.normalized();
  if (q.dot(q_raw_) < 0) q.coeffs() = -q.coeffs();  // stay in one hemisphere
  if (options_.kind == FilterOptions::kNone) {
    w_ = Log(q * q_raw_.conjugate()) / dt;
    q_ = q_raw_ = q;
    return;
  }
  const Eigen::Vector3d w_raw = Log(q * q_raw_.conjugate()) / dt;
  w_ += Alpha(options_.orientation_d_cutoff_hz, dt) * (w_raw - w_);
  const double cutoff = options_.orientation_min_cutoff_hz + options_.orientation_beta * w_.norm();
  q_ = q_.slerp(Alpha(cutoff, dt), q).normalized();
  q_raw_ = q;
}

Result<FilteredPose> PoseFilter::Update(
    int64_t t_ns, const Eigen::Vector3d& position_in_world,
    const std::optional<Eigen::Quaterniond>& world_from_object) {
  if (initialized_ && t_ns <= t_ns_) {
    return InvalidArgument("filter: measurement at " + std::to_string(t_ns) +
                           " ns is not after the previous one at " + std::to_string(t_ns_) + " ns");
  }
  if (!initialized_ || NsToSeconds(t_ns - t_ns_) > options_.reset_gap_s) {
    Restart(t_ns, position_in_world, world_from_object);
    return Predict(t_ns);
  }
  const double dt = NsToSeconds(t_ns - t_ns_);
  const Eigen::Vector3d& z = position_in_world;
  switch (options_.kind) {
    case FilterOptions::kNone:
      v_ = (z - x_raw_) / dt;
      x_ = z;
      break;
    case FilterOptions::kOneEuro: {
      const Eigen::Vector3d dx = (z - x_raw_) / dt;
      v_ += Alpha(options_.one_euro_d_cutoff_hz, dt) * (dx - v_);
      const double cutoff = options_.one_euro_min_cutoff_hz + options_.one_euro_beta * v_.norm();
      x_ += Alpha(cutoff, dt) * (z - x_);
      break;
    }
    case FilterOptions::kKalman: {
      // Predict: F = [1 dt; 0 1], Q = q [dt^3/3 dt^2/2; dt^2/2 dt].
      x_ += v_ * dt;
      Eigen::Matrix2d F;
      F << 1, dt, 0, 1;
      const double q = options_.kalman_accel_psd;
      Eigen::Matrix2d Q;
      Q << q * dt * dt * dt / 3, q * dt * dt / 2, q * dt * dt / 2, q * dt;
      P_ = F * P_ * F.transpose() + Q;
      // Update with H = [1 0].
      const double r = options_.kalman_measurement_sigma_m;
      const double S = P_(0, 0) + r * r;
      const Eigen::Vector2d K = P_.col(0) / S;
      const Eigen::Vector3d innovation = z - x_;
      x_ += K[0] * innovation;
      v_ += K[1] * innovation;
      // P = (I - K H) P, symmetrised against round-off.
      const Eigen::Matrix2d I_KH = Eigen::Matrix2d::Identity() - K * Eigen::RowVector2d(1, 0);
      P_ = I_KH * P_;
      P_ = 0.5 * (P_ + P_.transpose()).eval();
      break;
    }
  }
  x_raw_ = z;
  t_ns_ = t_ns;
  if (world_from_object) {
    if (!has_q_) {
      has_q_ = true;
      q_ = q_raw_ = world_from_object->normalized();
      w_.setZero();
    } else {
      UpdateOrientation(NsToSeconds(t_ns - t_q_ns_), *world_from_object);
    }
    t_q_ns_ = t_ns;
  }
  return Predict(t_ns);
}

Result<FilteredPose> PoseFilter::Predict(int64_t t_ns) const {
  if (!initialized_) return FailedPrecondition("filter: no measurement yet");
  FilteredPose out;
  out.t_ns = t_ns;
  out.position_in_world = x_ + v_ * NsToSeconds(t_ns - t_ns_);
  out.velocity_in_world = v_;
  out.has_orientation = has_q_;
  if (has_q_) {
    out.world_from_object = (Exp(w_ * NsToSeconds(t_ns - t_q_ns_)) * q_).normalized();
    out.angular_velocity_in_world = w_;
  }
  return out;
}

}  // namespace cvbar
