// The published poses' lag and jitter on the synthetic rig (2 x 640x480,
// 30 Hz), as scripts/bench prints it: one table, each case with the raw
// (unfiltered) and the filtered figure for the default filter, then for
// kind one_euro (the old default) and kind none, and whether the target is
// met ("ok" / "MISSED"; the exit status is 0 either way: filter_lag_test
// asserts the targets for the default filter). See tests/vision/filter_lag.h
// for what each figure means and which frames count.
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "tests/vision/filter_lag.h"

namespace cvbar {
namespace {

using test::LagCase;
using test::LagFigures;

constexpr double kSeconds = 6.0;  // per case (the manoeuvres: 3 s)

// The filters compared: the default first, then the two other kinds with
// their default parameters.
std::vector<FilterOptions> Filters() {
  std::vector<FilterOptions> f(1);
  for (FilterOptions::Kind k :
       {FilterOptions::kOneEuro, FilterOptions::kNone, FilterOptions::kKalman}) {
    if (k == f[0].kind) continue;
    FilterOptions o;
    o.kind = k;
    f.push_back(o);
  }
  return f;
}

enum class Target { kNone, kFilteredNotAboveRaw, kFilteredAtMost, kHalfOfRaw };

struct Quantity {
  const char* name;
  double raw;  // NaN: no raw figure
  double filtered;
  Target target = Target::kNone;
  double limit = 0;  // kFilteredAtMost
};

std::string Num(double v) {
  if (std::isnan(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", v);
  return b;
}

void PrintCase(const LagCase& c, const std::vector<FilterOptions>& filters,
               const std::vector<LagFigures>& figures,
               std::vector<Quantity> (*quantities)(const LagFigures&)) {
  for (size_t i = 0; i < filters.size(); ++i) {
    const LagFigures& f = figures[i];
    char frames[32];
    std::snprintf(frames, sizeof frames, "%d/%d", f.counted, f.in_view);
    std::string label = FilterKindName(filters[i].kind);
    if (i == 0) label += "*";
    bool first = true;
    for (const Quantity& q : quantities(f)) {
      std::string target, status;
      switch (q.target) {
        case Target::kNone:
          break;
        case Target::kFilteredNotAboveRaw:
          target = "filtered <= raw";
          // (Kind none differs from raw by a quaternion's renormalisation.)
          status = q.filtered <= q.raw * (1 + 1e-9) ? "ok" : "MISSED";
          break;
        case Target::kFilteredAtMost:
          target = "filtered <= " + Num(q.limit);
          status = q.filtered <= q.limit ? "ok" : "MISSED";
          break;
        case Target::kHalfOfRaw:
          target = "filtered <= raw / 2";
          status = 2 * q.filtered <= q.raw ? "ok" : "MISSED";
          break;
      }
      if (f.counted == 0 && q.target != Target::kNone) status = "MISSED";  // nothing measured
      char line[256];
      std::snprintf(line, sizeof line, "%-20s %-10s %-8s %-30s %10s %10s  %-20s %s",
                    first ? c.name.c_str() : "", first ? label.c_str() : "", first ? frames : "",
                    q.name, Num(q.raw).c_str(), Num(q.filtered).c_str(), target.c_str(),
                    status.c_str());
      std::string text = line;
      text.erase(text.find_last_not_of(' ') + 1);
      std::printf("%s\n", text.c_str());
      first = false;
    }
  }
}

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::vector<Quantity> MovingMarker(const LagFigures& f) {
  return {{"position RMS [mm]", f.raw_position_rms_m * 1e3, f.filtered_position_rms_m * 1e3,
           Target::kFilteredNotAboveRaw},
          {"position max [mm]", f.raw_position_max_m * 1e3, f.filtered_position_max_m * 1e3},
          {"position lag [ms]", f.raw_position_lag_ms, f.filtered_position_lag_ms},
          {"velocity RMS error [mm/s]", kNan, f.velocity_rms_mps * 1e3}};
}

std::vector<Quantity> TurningBody(const LagFigures& f) {
  return {{"orientation RMS [deg]", f.raw_orientation_rms_deg, f.filtered_orientation_rms_deg,
           Target::kFilteredNotAboveRaw},
          {"orientation lag [ms]", f.raw_orientation_lag_ms, f.filtered_orientation_lag_ms},
          {"origin position RMS [mm]", f.raw_position_rms_m * 1e3, f.filtered_position_rms_m * 1e3,
           Target::kFilteredAtMost, 1.0},
          {"angular velocity RMS err [deg/s]", kNan, f.angular_velocity_rms_deg_s},
          {"velocity RMS error [mm/s]", kNan, f.velocity_rms_mps * 1e3}};
}

std::vector<Quantity> StillMarker(const LagFigures& f) {
  return {{"jitter RMS [mm]", f.raw_jitter_m * 1e3, f.filtered_jitter_m * 1e3, Target::kHalfOfRaw},
          {"position RMS [mm]", f.raw_position_rms_m * 1e3, f.filtered_position_rms_m * 1e3}};
}

std::vector<Quantity> StillBody(const LagFigures& f) {
  return {
      {"position jitter RMS [mm]", f.raw_jitter_m * 1e3, f.filtered_jitter_m * 1e3,
       Target::kHalfOfRaw},
      {"orientation jitter RMS [deg]", f.raw_jitter_deg, f.filtered_jitter_deg, Target::kHalfOfRaw},
      {"position RMS [mm]", f.raw_position_rms_m * 1e3, f.filtered_position_rms_m * 1e3},
      {"orientation RMS [deg]", f.raw_orientation_rms_deg, f.filtered_orientation_rms_deg}};
}

std::vector<Quantity> Manoeuvre(const LagFigures& f) {
  return {
      {"peak error, 0.3 s after [mm]", f.raw_window_peak_m * 1e3, f.filtered_window_peak_m * 1e3},
      {"RMS error, 0.3 s after [mm]", f.raw_window_rms_m * 1e3, f.filtered_window_rms_m * 1e3},
      {"position RMS, whole run [mm]", f.raw_position_rms_m * 1e3,
       f.filtered_position_rms_m * 1e3}};
}

int Run() {
  const std::vector<FilterOptions> filters = Filters();
  std::printf(
      "2 x 640x480 at 30 Hz; errors against the truth of the capture time; the first 0.5 s in view "
      "skipped;\nframes: counted/in view; * the default filter; lag: error along the motion / "
      "speed\n");
  std::printf("%-20s %-10s %-8s %-30s %10s %10s  %s\n", "case", "filter", "frames", "quantity",
              "raw", "filtered", "target");
  struct Spec {
    std::string name;
    SyntheticScene scene;
    std::string prop;
    double seconds;
    double event_s;
    std::vector<Quantity> (*quantities)(const LagFigures&);
  };
  std::vector<Spec> specs;
  for (double v : {0.2, 0.5, 1.0}) {
    char n[32];
    std::snprintf(n, sizeof n, "marker %.1f m/s", v);
    specs.push_back({n, LinearMarkerScene(v), "ball", kSeconds, -1, MovingMarker});
  }
  for (double r : {20.0, 60.0, 120.0}) {
    char n[32];
    std::snprintf(n, sizeof n, "body %.0f deg/s", r);
    specs.push_back({n, TurningBodyScene(r), "body", kSeconds, -1, TurningBody});
  }
  specs.push_back({"still marker", StaticMarkerScene(), "ball", kSeconds, -1, StillMarker});
  specs.push_back({"still body", StillBodyScene(), "body", kSeconds, -1, StillBody});
  specs.push_back(
      {"0.5 m/s, stop", StoppingMarkerScene(0.5, 1.5, false), "ball", 3.0, 1.5, Manoeuvre});
  specs.push_back(
      {"0.5 m/s, reverse", StoppingMarkerScene(0.5, 1.5, true), "ball", 3.0, 1.5, Manoeuvre});

  for (Spec& s : specs) {
    Result<LagCase> c = test::LagCaseForProp(std::move(s.scene), s.prop, s.seconds);
    if (!c.ok()) {
      std::fprintf(stderr, "filter_lag_bench: %s\n", c.status().ToString().c_str());
      return 1;
    }
    c->name = s.name;
    c->event_s = s.event_s;
    Result<std::vector<LagFigures>> f = test::MeasureFilterLag(*c, filters);
    if (!f.ok()) {
      std::fprintf(stderr, "filter_lag_bench: %s\n", f.status().ToString().c_str());
      return 1;
    }
    PrintCase(*c, filters, *f, s.quantities);
  }
  return 0;
}

}  // namespace
}  // namespace cvbar

int main() { return cvbar::Run(); }
