#include "server/vision/pose_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <functional>
#include <random>
#include <string>

namespace cvbar {
namespace {

constexpr int64_t kStepNs = 10'000'000;  // 100 Hz
constexpr double kDt = 1e-2;

FilterOptions Kind(FilterOptions::Kind kind) {
  FilterOptions o;
  o.kind = kind;
  return o;
}

// A Kalman filter told the noise the test adds (1 mm per axis by default).
FilterOptions Kalman(double sigma_m = 0.001) {
  FilterOptions o = Kind(FilterOptions::kKalman);
  o.kalman_measurement_sigma_m = sigma_m;
  return o;
}

double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return Eigen::AngleAxisd(a.conjugate() * b).angle();
}

// Runs a filter over truth(t) + N(0, sigma^2) per axis for `seconds`;
// returns the RMS 3D error of the raw and the filtered positions over the
// second half (after the start-up transient).
std::pair<double, double> RawAndFilteredRms(const FilterOptions& options,
                                            const std::function<Eigen::Vector3d(double)>& truth,
                                            double sigma, double seconds) {
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0, sigma);
  PoseFilter f(options);
  const int n = static_cast<int>(seconds / kDt);
  double raw = 0, filtered = 0;
  int counted = 0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d x = truth(k * kDt);
    const Eigen::Vector3d z = x + Eigen::Vector3d(noise(gen), noise(gen), noise(gen));
    const auto p = f.Update(k * kStepNs, Rigid3d::Translation(z), 3);
    EXPECT_TRUE(p.ok());
    if (k < n / 2) continue;
    raw += (z - x).squaredNorm();
    filtered += (p->world_from_object.translation - x).squaredNorm();
    ++counted;
  }
  return {std::sqrt(raw / counted), std::sqrt(filtered / counted)};
}

TEST(PoseFilter, KalmanFollowsConstantVelocityWithoutLag) {
  const Eigen::Vector3d x0(0.1, 0.2, 0.5), v(0.5, -0.2, 0.1);
  PoseFilter f(Kind(FilterOptions::kKalman));
  Eigen::Vector3d last_error;
  PoseSample last;
  for (int k = 0; k < 300; ++k) {
    const auto p = f.Update(k * kStepNs, Rigid3d::Translation(x0 + v * (k * kDt)), 3);
    ASSERT_TRUE(p.ok());
    last = *p;
    last_error = p->world_from_object.translation - (x0 + v * (k * kDt));
  }
  EXPECT_LT(last_error.norm(), 1e-5);
  EXPECT_LT((last.velocity_in_world - v).norm(), 1e-3 * v.norm());
  // Prediction 50 ms ahead lands on the line.
  const auto ahead = f.Predict(299 * kStepNs + 50'000'000);
  ASSERT_TRUE(ahead.ok());
  EXPECT_LT((ahead->world_from_object.translation - (x0 + v * (2.99 + 0.05))).norm(), 1e-4);
}

TEST(PoseFilter, KalmanVelocityConvergesUnderNoise) {
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0, 0.001);
  const Eigen::Vector3d x0(0, 0, 0.4), v(0.3, 0.1, -0.2);
  FilterOptions o = Kind(FilterOptions::kKalman);
  o.kalman_measurement_sigma_m = 0.001;  // the noise below
  PoseFilter f(o);
  double bias_sum = 0, v_err = 0;
  Eigen::Vector3d v_sum = Eigen::Vector3d::Zero();
  int counted = 0;
  for (int k = 0; k < 1000; ++k) {
    const Eigen::Vector3d x = x0 + v * (k * kDt);
    const auto p =
        f.Update(k * kStepNs,
                 Rigid3d::Translation(x + Eigen::Vector3d(noise(gen), noise(gen), noise(gen))), 3);
    ASSERT_TRUE(p.ok());
    if (k < 200) continue;
    // Lag shows as a bias along -v; noise averages out.
    bias_sum += (p->world_from_object.translation - x).dot(v.normalized());
    v_sum += p->velocity_in_world;
    v_err += (p->velocity_in_world - v).squaredNorm();
    ++counted;
  }
  EXPECT_LT(std::abs(bias_sum / counted), 2e-4);   // m
  EXPECT_LT((v_sum / counted - v).norm(), 0.005);  // m/s: unbiased
  // Far below the noise of raw finite differences, sqrt(3 * 2) sigma / dt.
  EXPECT_LT(std::sqrt(v_err / counted), 0.25 * std::sqrt(6.0) * 0.001 / kDt);
}

TEST(PoseFilter, OneEuroLagMatchesItsCutoffAndVelocityConverges) {
  const Eigen::Vector3d v(0.4, 0.0, -0.3);  // 0.5 m/s
  const FilterOptions o = Kind(FilterOptions::kOneEuro);
  PoseFilter f(o);
  PoseSample last;
  for (int k = 0; k < 400; ++k) {
    const auto p = f.Update(k * kStepNs, Rigid3d::Translation(v * (k * kDt)), 3);
    ASSERT_TRUE(p.ok());
    last = *p;
  }
  // Velocity: the raw differences are exact, their low-pass converges.
  EXPECT_LT((last.velocity_in_world - v).norm(), 1e-4);
  // Steady-state lag of a first-order low-pass with factor a on a ramp:
  // |v| dt (1 - a) / a, where the cutoff is min_cutoff + beta |v|.
  const double fc = o.one_euro_min_cutoff_hz + o.one_euro_beta * v.norm();
  const double a = 2 * M_PI * fc * kDt / (2 * M_PI * fc * kDt + 1);
  const double expected_lag = v.norm() * kDt * (1 - a) / a;
  const Eigen::Vector3d error = last.world_from_object.translation - v * 3.99;
  EXPECT_NEAR(error.norm(), expected_lag, 0.02 * expected_lag);
  EXPECT_LT(error.dot(v), 0);     // behind, not ahead
  EXPECT_LT(expected_lag, 0.01);  // under 1 cm at 0.5 m/s with the defaults
}

TEST(PoseFilter, OneEuroAdaptsLagToSpeed) {
  auto lag_s = [](double speed, double beta) {
    FilterOptions o = Kind(FilterOptions::kOneEuro);
    o.one_euro_beta = beta;
    PoseFilter f(o);
    const Eigen::Vector3d v(speed, 0, 0);
    Eigen::Vector3d last;
    for (int k = 0; k < 500; ++k)
      last = f.Update(k * kStepNs, Rigid3d::Translation(v * (k * kDt)), 3)
                 ->world_from_object.translation;
    return (v * 4.99 - last).norm() / speed;  // lag in seconds
  };
  // With beta, fast motion is followed much more closely (in time) than slow
  // motion; without it the lag is the same 1 Hz low-pass at every speed.
  EXPECT_LT(lag_s(2.0, 20.0), 0.2 * lag_s(0.05, 20.0));
  EXPECT_LT(lag_s(2.0, 20.0), 0.05 * lag_s(2.0, 0.0));
  EXPECT_NEAR(lag_s(2.0, 0.0), lag_s(0.05, 0.0), 1e-6);
}

TEST(PoseFilter, ReducesNoiseOnStaticAndSlowTargets) {
  const auto still = [](double) { return Eigen::Vector3d(0.05, -0.1, 0.6); };
  // A slow circle: radius 2 cm, one turn in 10 s (1.3 cm/s).
  const auto slow = [](double t) {
    const double w = 2 * M_PI / 10.0;
    return Eigen::Vector3d(0.02 * std::cos(w * t), 0.02 * std::sin(w * t), 0.5);
  };
  // With the defaults and 1 mm noise at 100 Hz the 1-euro filter keeps about
  // 22 % of the noise at rest and 69 % on the slow circle (lag dominates);
  // the Kalman filter about 69 % in both (it has no lag on slow motion).
  for (auto kind : {FilterOptions::kOneEuro, FilterOptions::kKalman}) {
    const FilterOptions options = kind == FilterOptions::kKalman ? Kalman() : Kind(kind);
    const auto [raw_still, filt_still] = RawAndFilteredRms(options, still, 0.001, 30.0);
    EXPECT_LT(filt_still, (kind == FilterOptions::kOneEuro ? 0.4 : 0.8) * raw_still)
        << "kind " << kind;
    const auto [raw_slow, filt_slow] = RawAndFilteredRms(options, slow, 0.001, 30.0);
    EXPECT_LT(filt_slow, 0.85 * raw_slow) << "kind " << kind;
  }
  // kNone is the raw measurement.
  const auto [raw, none] = RawAndFilteredRms(Kind(FilterOptions::kNone), still, 0.001, 5.0);
  EXPECT_NEAR(none, raw, 1e-12);
}

TEST(PoseFilter, OrientationNoiseIsReduced) {
  std::mt19937 gen(std::rand());
  const double sigma = 0.5 * M_PI / 180;  // 0.5 degree per axis
  std::normal_distribution<double> noise(0, sigma);
  const Eigen::Quaterniond truth = Eigen::Quaterniond(0.3, -0.5, 0.2, 0.7).normalized();
  for (auto kind : {FilterOptions::kOneEuro, FilterOptions::kKalman}) {
    FilterOptions o = Kind(kind);
    o.kalman_orientation_sigma_rad = sigma;  // the noise below
    PoseFilter f(o);
    double raw = 0, filtered = 0;
    int counted = 0;
    for (int k = 0; k < 2000; ++k) {
      const Eigen::Vector3d r(noise(gen), noise(gen), noise(gen));
      Eigen::Quaterniond q =
          Eigen::Quaterniond(Eigen::AngleAxisd(r.norm(), r.normalized())) * truth;
      if (k % 2) q.coeffs() = -q.coeffs();  // sign flips are the same rotation
      const auto p = f.Update(k * kStepNs, Rigid3d(q, Eigen::Vector3d::Zero()), 6);
      ASSERT_TRUE(p.ok());
      ASSERT_TRUE(p->dof == 6);
      if (k < 1000) continue;
      raw += std::pow(AngleBetween(q, truth), 2);
      filtered += std::pow(AngleBetween(p->world_from_object.rotation, truth), 2);
      ++counted;
    }
    EXPECT_LT(std::sqrt(filtered / counted), 0.5 * std::sqrt(raw / counted)) << "kind " << kind;
  }
}

TEST(PoseFilter, AngularVelocityConvergesAndLagMatchesCutoff) {
  const Eigen::Vector3d w(0.0, 1.0, 0.5);  // rad/s, world frame
  const Eigen::Quaterniond q0 = Eigen::Quaterniond(0.9, 0.1, -0.3, 0.2).normalized();
  auto truth = [&](double t) {
    return Eigen::Quaterniond(Eigen::AngleAxisd(w.norm() * t, w.normalized())) * q0;
  };
  const FilterOptions o = Kind(FilterOptions::kOneEuro);
  PoseFilter f(o);
  PoseSample last;
  for (int k = 0; k < 400; ++k)
    last = *f.Update(k * kStepNs, Rigid3d(truth(k * kDt), Eigen::Vector3d::Zero()), 6);
  EXPECT_LT((last.angular_velocity_in_world - w).norm(), 1e-4);
  const double fc = o.orientation_min_cutoff_hz + o.orientation_beta * w.norm();
  const double a = 2 * M_PI * fc * kDt / (2 * M_PI * fc * kDt + 1);
  const double expected_lag = w.norm() * kDt * (1 - a) / a;
  EXPECT_NEAR(AngleBetween(last.world_from_object.rotation, truth(3.99)), expected_lag,
              0.05 * expected_lag);
  // Prediction by the angular velocity compensates that lag exactly.
  const double lag_s = expected_lag / w.norm();
  const auto ahead = f.Predict(399 * kStepNs + static_cast<int64_t>(lag_s * 1e9));
  ASSERT_TRUE(ahead.ok());
  EXPECT_LT(AngleBetween(ahead->world_from_object.rotation, truth(3.99)), 0.05 * expected_lag);
  // An update without orientation carries it forward at that rate.
  const auto no_q = f.Update(400 * kStepNs, Rigid3d(), 3);
  ASSERT_TRUE(no_q.ok());
  ASSERT_TRUE(no_q->dof == 6);
  EXPECT_NEAR(AngleBetween(no_q->world_from_object.rotation, last.world_from_object.rotation),
              w.norm() * kDt, 1e-6);
}

// The orientation filter's constant-rate model follows a steady turn with no
// steady-state lag (the 1-euro filter lags it, see above).
TEST(PoseFilter, KalmanFollowsAConstantRateTurnWithoutLag) {
  const Eigen::Vector3d w(0.3, 2.0, -0.4);  // rad/s, about 120 deg/s
  const Eigen::Quaterniond q0 = Eigen::Quaterniond(0.9, 0.1, -0.3, 0.2).normalized();
  auto truth = [&](double t) { return RotationExp(w * t) * q0; };
  PoseFilter f(Kind(FilterOptions::kKalman));
  PoseSample last;
  for (int k = 0; k < 300; ++k)
    last = *f.Update(k * kStepNs, Rigid3d(truth(k * kDt), Eigen::Vector3d::Zero()), 6);
  EXPECT_LT(AngleBetween(last.world_from_object.rotation, truth(2.99)), 1e-4);
  EXPECT_LT((last.angular_velocity_in_world - w).norm(), 1e-3 * w.norm());
  const auto ahead = f.Predict(299 * kStepNs + 20'000'000);
  ASSERT_TRUE(ahead.ok());
  EXPECT_LT(AngleBetween(ahead->world_from_object.rotation, truth(3.01)), 1e-4);
}

// A dead stop breaks the constant-velocity model: the normalised innovation
// rises and the adaptation raises the gain, so the overshoot is a fraction of
// what the same filter without adaptation makes.
TEST(PoseFilter, AdaptationCutsTheOvershootOfADeadStop) {
  auto peak_after_stop = [](bool adaptive) {
    std::mt19937 gen(11);
    std::normal_distribution<double> noise(0, 0.0002);
    FilterOptions o = Kind(FilterOptions::kKalman);
    o.adaptive_gain = adaptive;
    PoseFilter f(o);
    const Eigen::Vector3d v(0.5, 0, 0);
    double peak = 0;
    for (int k = 0; k < 300; ++k) {
      const double t = std::min(k * kDt, 2.0);  // moving for 2 s, then still
      const Eigen::Vector3d x = v * t;
      const auto p = f.Update(
          k * kStepNs,
          Rigid3d::Translation(x + Eigen::Vector3d(noise(gen), noise(gen), noise(gen))), 3);
      if (k * kDt > 2.0) peak = std::max(peak, (p->world_from_object.translation - x).norm());
    }
    return peak;
  };
  const double with = peak_after_stop(true), without = peak_after_stop(false);
  EXPECT_LT(with, 0.6 * without) << "peak " << with * 1e3 << " mm vs " << without * 1e3 << " mm";
}

TEST(PoseFilter, RejectsOutOfOrderAndRestartsAfterAGap) {
  PoseFilter f(Kind(FilterOptions::kKalman));
  EXPECT_EQ(f.Predict(0).status().code(), StatusCode::kFailedPrecondition);
  for (int k = 0; k < 50; ++k)
    ASSERT_TRUE(
        f.Update(k * kStepNs, Rigid3d::Translation(Eigen::Vector3d(0.01 * k, 0, 0)), 3).ok());
  const PoseSample before = *f.Predict(49 * kStepNs);
  const auto late = f.Update(49 * kStepNs, Rigid3d::Translation(Eigen::Vector3d(5, 5, 5)), 3);
  ASSERT_FALSE(late.ok());
  EXPECT_EQ(late.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(f.Predict(49 * kStepNs)->world_from_object.translation,
            before.world_from_object.translation);
  EXPECT_GT(before.velocity_in_world.x(), 0.5);
  // 1 s later (beyond reset_gap_s = 0.5 s): a fresh start.
  const auto fresh =
      f.Update(49 * kStepNs + 1'000'000'000, Rigid3d::Translation(Eigen::Vector3d(-1, 2, 3)), 3);
  ASSERT_TRUE(fresh.ok());
  EXPECT_EQ(fresh->world_from_object.translation, Eigen::Vector3d(-1, 2, 3));
  EXPECT_EQ(fresh->velocity_in_world, Eigen::Vector3d::Zero());
  f.Reset();
  EXPECT_FALSE(f.initialized());
}

TEST(PoseFilter, NoneReportsFiniteDifferenceVelocity) {
  PoseFilter f(Kind(FilterOptions::kNone));
  ASSERT_TRUE(f.Update(0, Rigid3d(), 3).ok());
  const auto p = f.Update(kStepNs, Rigid3d::Translation(Eigen::Vector3d(0.01, -0.02, 0.005)), 3);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->world_from_object.translation, Eigen::Vector3d(0.01, -0.02, 0.005));
  EXPECT_LT((p->velocity_in_world - Eigen::Vector3d(1.0, -2.0, 0.5)).norm(), 1e-9);
}

TEST(FilterOptions, CheckNamesTheField) {
  FilterOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.one_euro_min_cutoff_hz = 0;
  EXPECT_NE(o.Check().message().find("filter.one_euro_min_cutoff_hz"), std::string::npos);
  o = {};
  o.one_euro_beta = -1;
  EXPECT_NE(o.Check().message().find("filter.one_euro_beta"), std::string::npos);
  o = {};
  o.kalman_accel_psd = 0;
  EXPECT_NE(o.Check().message().find("filter.kalman_accel_psd"), std::string::npos);
  o = {};
  o.kalman_measurement_sigma_m = -1;
  EXPECT_NE(o.Check().message().find("filter.kalman_measurement_sigma_m"), std::string::npos);
  o = {};
  o.orientation_d_cutoff_hz = 0;
  EXPECT_NE(o.Check().message().find("filter.orientation_d_cutoff_hz"), std::string::npos);
  o = {};
  o.reset_gap_s = 0;
  EXPECT_NE(o.Check().message().find("filter.reset_gap_s"), std::string::npos);
  o = {};
  o.kind = static_cast<FilterOptions::Kind>(7);
  EXPECT_NE(o.Check().message().find("filter.kind"), std::string::npos);
}

// The poison: a measurement sigma of 1e200 squares to infinity, and
// the old filter then returned NaN positions and velocities for every frame.
// FilterOptions::Check() accepts it (the daemon's option table refuses it),
// so the filter itself must recover: it restarts at each measurement, says
// so once, and never returns a non-finite pose.
TEST(PoseFilter, NonFiniteStateRestartsAtTheMeasurement) {
  for (const char* which : {"position", "orientation"}) {
    FilterOptions o = Kind(FilterOptions::kKalman);
    if (std::string(which) == "position")
      o.kalman_measurement_sigma_m = 1e200;
    else
      o.kalman_orientation_sigma_rad = 1e200;
    ASSERT_TRUE(o.Check().ok());
    PoseFilter f(o, Eigen::Vector3d::Zero(), "head");
    for (int k = 0; k < 20; ++k) {
      const Rigid3d measured(
          Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * k, Eigen::Vector3d::UnitY())),
          Eigen::Vector3d(0.1 + 0.001 * k, 0.2, 0.5));
      const Result<PoseSample> p = f.Update(k * kStepNs, measured, 6);
      ASSERT_TRUE(p.ok()) << which << " frame " << k;
      ASSERT_TRUE(p->world_from_object.translation.allFinite()) << which << " frame " << k;
      ASSERT_TRUE(p->world_from_object.rotation.coeffs().allFinite()) << which << " frame " << k;
      ASSERT_TRUE(p->velocity_in_world.allFinite()) << which << " frame " << k;
      ASSERT_TRUE(p->angular_velocity_in_world.allFinite()) << which << " frame " << k;
      // Restarted: the measurement itself comes back.
      EXPECT_NEAR((p->world_from_object.translation - measured.translation).norm(), 0, 1e-12);
    }
    EXPECT_EQ(f.nonfinite_resets(), 19u) << which;  // every update after the first
  }
  // Sane options never reset.
  PoseFilter sane(Kind(FilterOptions::kKalman));
  for (int k = 0; k < 20; ++k)
    ASSERT_TRUE(sane.Update(k * kStepNs, Rigid3d::Translation({0.001 * k, 0, 0}), 3).ok());
  EXPECT_EQ(sane.nonfinite_resets(), 0u);
}

TEST(PoseFilter, NonFiniteMeasurementIsRefusedAndChangesNothing) {
  PoseFilter f(Kind(FilterOptions::kKalman));
  ASSERT_TRUE(f.Update(0, Rigid3d::Translation({0.1, 0.2, 0.3}), 3).ok());
  const Result<PoseSample> bad =
      f.Update(kStepNs, Rigid3d::Translation({std::nan(""), 0.2, 0.3}), 3);
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  const Result<PoseSample> now = f.Predict(kStepNs);
  ASSERT_TRUE(now.ok());
  EXPECT_TRUE(now->world_from_object.translation.allFinite());
  EXPECT_EQ(f.nonfinite_resets(), 0u);
}

}  // namespace
}  // namespace cvbar
