#include "server/trackd/parameters.h"

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <functional>
#include <type_traits>

#include "server/trackd/config.h"

namespace cvbar {
namespace {

// One parameter: where it lives in TrackerOptions (per object for filters).
struct Def {
  std::string key;
  std::string help;
  std::function<std::string(const TrackerOptions&)> get;
  std::function<Status(const std::string& value, TrackerOptions*)> set;
};

std::string Text(bool v) { return v ? "true" : "false"; }
std::string Text(int v) { return std::to_string(v); }
std::string Text(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest round-trip form
  return std::string(buf, r.ptr);
}

// Parses `value` as YAML, like the config file ("expected a number").
template <typename T>
Status Parse(const std::string& key, const std::string& value, T* out) {
  const char* expected = std::is_same_v<T, bool> ? "true or false"
                         : std::is_integral_v<T> ? "an integer"
                                                 : "a number";
  try {
    const YAML::Node n = YAML::Load(value);
    if (!n.IsScalar()) throw YAML::Exception(YAML::Mark(), "not a scalar");
    *out = n.as<T>();
  } catch (const YAML::Exception&) {
    return InvalidArgument(key + " = '" + value + "': expected " + expected);
  }
  if constexpr (std::is_floating_point_v<T>)
    if (!std::isfinite(*out)) return InvalidArgument(key + " = '" + value + "': must be finite");
  return OkStatus();
}

// A field reached through `field` (non-null for options it applies to).
template <typename T>
Def Field(std::string key, std::string help, std::function<T*(TrackerOptions*)> field) {
  Def d;
  d.key = key;
  d.help = std::move(help);
  d.get = [field](const TrackerOptions& o) {
    return Text(*field(const_cast<TrackerOptions*>(&o)));
  };
  d.set = [field, key](const std::string& value, TrackerOptions* o) {
    T v{};
    CVBAR_RETURN_IF_ERROR(Parse(key, value, &v));
    *field(o) = v;
    return OkStatus();
  };
  return d;
}

#define CVBAR_PARAM(type, key, member, help) \
  Field<type>(key, help, [](TrackerOptions* o) { return &o->member; })

std::vector<Def> Defs(const TrackerOptions& options) {
  std::vector<Def> d = {
      CVBAR_PARAM(int, "pipeline.motion.delta1", front_end.motion.delta1,
                  "still when the frame difference is below this, grey levels [1, 255]"),
      CVBAR_PARAM(int, "pipeline.motion.delta2", front_end.motion.delta2,
                  "moving when the background difference is above this, grey levels [0, 254]"),
      CVBAR_PARAM(int, "pipeline.motion.min_region_pixels", front_end.motion.min_region_pixels,
                  "smallest moving region, subsampled pixels [1, 1e6]"),
      CVBAR_PARAM(bool, "pipeline.colour.grey_world", front_end.colour.grey_world,
                  "correct the illumination colour (grey world)"),
      CVBAR_PARAM(double, "pipeline.colour.max_gain", front_end.colour.max_gain,
                  "largest grey-world gain [1, 8]"),
      CVBAR_PARAM(double, "pipeline.blobs.min_area", front_end.blobs.min_area,
                  "smallest blob, pixels (>= 1, <= max_area)"),
      CVBAR_PARAM(double, "pipeline.blobs.max_area", front_end.blobs.max_area,
                  "largest blob, pixels (>= min_area)"),
      CVBAR_PARAM(double, "pipeline.blobs.min_roundness", front_end.blobs.min_roundness,
                  "roundness gate [0, 1]"),
      CVBAR_PARAM(double, "pipeline.blobs.min_fill", front_end.blobs.min_fill,
                  "fill gate, labelled pixels / area [0, 1]"),
      CVBAR_PARAM(bool, "pipeline.front_end.use_motion_filter", front_end.use_motion_filter,
                  "search moving regions (false: only around predictions)"),
      CVBAR_PARAM(int, "pipeline.front_end.window_px", front_end.window_px,
                  "search window half-size around a predicted marker, pixels [1, 4096]"),
      CVBAR_PARAM(int, "pipeline.front_end.full_scan_every", front_end.full_scan_every,
                  "search the whole image every n-th frame (0: only when lost)"),
      CVBAR_PARAM(double, "pipeline.correspondence.max_epipolar_px", correspondence.max_epipolar_px,
                  "epipolar distance gate, pixels (> 0)"),
      CVBAR_PARAM(double, "pipeline.correspondence.max_reprojection_px",
                  correspondence.max_reprojection_px,
                  "third-camera reprojection gate, pixels (> 0)"),
      CVBAR_PARAM(double, "pipeline.triangulation.max_reprojection_px",
                  triangulation.max_reprojection_px, "outlier view gate, pixels (> 0)"),
      CVBAR_PARAM(double, "pipeline.rigid_body.max_rms_m", rigid_body.max_rms_m,
                  "largest rigid-body fit residual, metres"),
  };
  // Per object: the pose filter. Objects are addressed by name.
  for (size_t i = 0; i < options.objects.size(); ++i) {
    const std::string p = "objects." + options.objects[i].name + ".filter.";
    auto f = [i](auto member) {
      return [i, member](TrackerOptions* o) { return &(o->objects[i].filter.*member); };
    };
    Def kind;
    kind.key = p + "kind";
    kind.help = "pose filter: none, one_euro or kalman";
    kind.get = [i](const TrackerOptions& o) -> std::string {
      return FilterKindName(o.objects[i].filter.kind);
    };
    kind.set = [i, key = kind.key](const std::string& v, TrackerOptions* o) {
      if (!ParseFilterKind(v, &o->objects[i].filter.kind))
        return InvalidArgument(key + " = '" + v + "': must be none, one_euro or kalman");
      return OkStatus();
    };
    d.push_back(std::move(kind));
    using F = FilterOptions;
    d.push_back(Field<double>(p + "kalman_accel_psd",
                              "Kalman white-acceleration density, (m/s^2)^2/Hz (> 0)",
                              f(&F::kalman_accel_psd)));
    d.push_back(Field<double>(p + "kalman_measurement_sigma_m",
                              "Kalman position measurement sigma, metres (> 0)",
                              f(&F::kalman_measurement_sigma_m)));
    d.push_back(Field<double>(p + "kalman_orientation_sigma_rad",
                              "Kalman orientation measurement sigma, rad (> 0)",
                              f(&F::kalman_orientation_sigma_rad)));
    d.push_back(Field<bool>(p + "adaptive_gain", "Kalman manoeuvre adaptation on/off",
                            f(&F::adaptive_gain)));
    d.push_back(Field<double>(p + "one_euro_min_cutoff_hz", "1-euro cutoff at rest, Hz (> 0)",
                              f(&F::one_euro_min_cutoff_hz)));
    d.push_back(Field<double>(p + "one_euro_beta", "1-euro cutoff per m/s, Hz s/m (>= 0)",
                              f(&F::one_euro_beta)));
    d.push_back(Field<double>(p + "reset_gap_s", "restart the filter after a gap, seconds (> 0)",
                              f(&F::reset_gap_s)));
  }
  return d;
}

#undef CVBAR_PARAM

}  // namespace

std::vector<Parameter> ListTrackerParameters(const TrackerOptions& options) {
  std::vector<Parameter> out;
  for (const Def& d : Defs(options)) out.push_back({d.key, d.get(options), d.help});
  return out;
}

Status SetTrackerParameter(const std::string& key, const std::string& value,
                           TrackerOptions* options, Parameter* out) {
  for (const Def& d : Defs(*options)) {
    if (d.key != key) continue;
    TrackerOptions copy = *options;
    CVBAR_RETURN_IF_ERROR(d.set(value, &copy));
    if (Status s = CheckTrackerOptions(copy); !s.ok())
      return InvalidArgument(key + " = '" + value + "': " + s.message());
    *options = std::move(copy);
    if (out) *out = {d.key, d.get(*options), d.help};
    return OkStatus();
  }
  return NotFound("no parameter '" + key + "' (cvbar-pose params lists them)");
}

}  // namespace cvbar
