// The published poses against the synthetic rig's truth with the DEFAULT
// FilterOptions: the filter must not lag a marker at constant speed or a
// body turning at a constant rate (filtered error <= raw), must keep a
// turning body's origin within 1 mm, and must at least halve the jitter of a
// still marker and a still body. Also checks the instrument itself
// (tests/vision/filter_lag.h): no filter reads as raw, and a filter of known
// lag reads as that lag. 3 s per case at 30 Hz (the bench runs longer).
#include "tests/vision/filter_lag.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

namespace cvbar {
namespace {

using test::LagCase;
using test::LagFigures;

constexpr double kSeconds = 3.0;

LagFigures Measure(SyntheticScene scene, const std::string& prop,
                   const FilterOptions& filter = FilterOptions{}) {
  Result<LagCase> c = test::LagCaseForProp(std::move(scene), prop, kSeconds);
  EXPECT_TRUE(c.ok()) << c.status().ToString();
  if (!c.ok()) return {};
  Result<LagFigures> f = test::MeasureFilterLag(*c, filter);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? *f : LagFigures{};
}

// The statistics rest on enough frames, and the tracker kept the object.
void ExpectMeasured(const LagFigures& f, int min_frames) {
  EXPECT_GE(f.counted, min_frames);
  EXPECT_GE(f.counted, 0.95 * f.in_view) << "tracked " << f.counted << " of " << f.in_view;
}

TEST(FilterLag, MarkerAtConstantSpeedIsNotLagged) {
  for (double speed : {0.2, 0.5, 1.0}) {
    SCOPED_TRACE("marker at " + std::to_string(speed) + " m/s");
    const LagFigures f = Measure(LinearMarkerScene(speed), "ball");
    ExpectMeasured(f, 25);  // 1 m/s: two passes of 1.2 s minus their start-ups
    EXPECT_LE(f.filtered_position_rms_m, f.raw_position_rms_m)
        << "RMS error raw " << f.raw_position_rms_m * 1e3 << " mm, filtered "
        << f.filtered_position_rms_m * 1e3 << " mm; filtered lag " << f.filtered_position_lag_ms
        << " ms";
  }
}

TEST(FilterLag, TurningBodyIsNotLaggedAndItsOriginStaysWithinOneMillimetre) {
  for (double rate : {20.0, 60.0, 120.0}) {
    SCOPED_TRACE("body at " + std::to_string(rate) + " deg/s");
    const LagFigures f = Measure(TurningBodyScene(rate), "body");
    ExpectMeasured(f, 60);
    EXPECT_EQ(f.dof, 6);
    EXPECT_LE(f.filtered_orientation_rms_deg, f.raw_orientation_rms_deg)
        << "orientation RMS raw " << f.raw_orientation_rms_deg << " deg, filtered "
        << f.filtered_orientation_rms_deg << " deg; filtered lag " << f.filtered_orientation_lag_ms
        << " ms";
    EXPECT_LE(f.filtered_position_rms_m, 0.001)
        << "origin RMS raw " << f.raw_position_rms_m * 1e3 << " mm, filtered "
        << f.filtered_position_rms_m * 1e3 << " mm";
  }
}

TEST(FilterLag, StillMarkerJitterIsAtLeastHalved) {
  const LagFigures f = Measure(StaticMarkerScene(), "ball");
  ExpectMeasured(f, 60);
  EXPECT_GT(f.raw_jitter_m, 0.0);  // the rig's sensor noise moves the raw point
  EXPECT_LE(2 * f.filtered_jitter_m, f.raw_jitter_m)
      << "jitter raw " << f.raw_jitter_m * 1e3 << " mm, filtered " << f.filtered_jitter_m * 1e3
      << " mm";
}

TEST(FilterLag, StillBodyJitterIsAtLeastHalved) {
  const LagFigures f = Measure(StillBodyScene(), "body");
  ExpectMeasured(f, 60);
  EXPECT_GT(f.raw_jitter_deg, 0.0);
  EXPECT_LE(2 * f.filtered_jitter_m, f.raw_jitter_m)
      << "position jitter raw " << f.raw_jitter_m * 1e3 << " mm, filtered "
      << f.filtered_jitter_m * 1e3 << " mm";
  EXPECT_LE(2 * f.filtered_jitter_deg, f.raw_jitter_deg)
      << "orientation jitter raw " << f.raw_jitter_deg << " deg, filtered " << f.filtered_jitter_deg
      << " deg";
}

// A first-order low-pass y += a (x - y) at cutoff fc, sampled at dt, follows
// a ramp (x = v t) late by (1 - a) / a frames: a 1-euro filter with beta 0
// is one, so the instrument must read that lag, and none for no filter.
TEST(FilterLag, InstrumentReadsNoFilterAsRawAndAKnownLagAsThatLag) {
  FilterOptions none;
  none.kind = FilterOptions::kNone;
  FilterOptions slow;
  slow.kind = FilterOptions::kOneEuro;
  slow.one_euro_min_cutoff_hz = slow.orientation_min_cutoff_hz = 2.0;
  slow.one_euro_beta = slow.orientation_beta = 0.0;
  const double r = 2 * M_PI * 2.0 / 30.0, a = r / (r + 1);
  const double lag_ms = (1 - a) / a / 30.0 * 1e3;  // ~79.6 ms

  for (bool body : {false, true}) {
    SCOPED_TRACE(body ? "turning body" : "moving marker");
    Result<LagCase> c = body ? test::LagCaseForProp(TurningBodyScene(60), "body", 2.0)
                             : test::LagCaseForProp(LinearMarkerScene(0.2), "ball", 2.0);
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    Result<std::vector<LagFigures>> f = test::MeasureFilterLag(*c, {none, slow});
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    const LagFigures& n = (*f)[0];
    const LagFigures& s = (*f)[1];
    ExpectMeasured(n, 40);
    EXPECT_EQ(n.filtered_position_rms_m, n.raw_position_rms_m);
    EXPECT_EQ(n.filtered_jitter_m, n.raw_jitter_m);
    // (The rotation passes through a renormalisation: equal to round-off.)
    EXPECT_NEAR(n.filtered_orientation_rms_deg, n.raw_orientation_rms_deg, 1e-9);
    EXPECT_EQ(n.filtered_position_lag_ms, n.raw_position_lag_ms);
    if (body) {
      EXPECT_NEAR(n.raw_orientation_lag_ms, 0.0, 1.0);
      EXPECT_NEAR(s.filtered_orientation_lag_ms, lag_ms, 3.0);
      // Finite differences of the raw pose: noisy but unbiased (~3 deg/s RMS).
      EXPECT_LT(n.angular_velocity_rms_deg_s, 10.0);
    } else {
      EXPECT_NEAR(n.raw_position_lag_ms, 0.0, 1.0);
      EXPECT_NEAR(s.filtered_position_lag_ms, lag_ms, 3.0);
      // 0.2 m/s late by ~80 ms: ~16 mm behind.
      EXPECT_NEAR(s.filtered_position_rms_m, 0.2 * lag_ms * 1e-3, 0.003);
      EXPECT_LT(n.velocity_rms_mps, 0.03);  // ~10 mm/s
    }
  }
}

}  // namespace
}  // namespace cvbar
