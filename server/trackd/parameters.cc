#include "server/trackd/parameters.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <functional>
#include <type_traits>
#include <variant>

#include "server/trackd/config.h"
#include "server/trackd/yaml_fields.h"

namespace cvbar {

namespace {

// Image-space limits: no camera the front end accepts is wider than 4096
// pixels, so no window, run or pad can be longer, and no blob larger than
// such an image.
constexpr double kMaxImagePx = 4096;
constexpr double kMaxImageArea = kMaxImagePx * kMaxImagePx;
// Gates in pixels: a marker at 1.5 m spans some 20 pixels; a gate of 100
// pixels no longer tells any two markers apart, so it is the largest useful.
constexpr double kMaxGatePx = 100;

}  // namespace

template <>
const std::vector<OptionField<MotionFilterOptions>>& OptionFieldsOf() {
  using O = MotionFilterOptions;
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      // The history is a bit per frame in one byte.
      {"history_x", &O::history_x, {1, 8, "frames"}, kFileOnly, "still/not-still history"},
      {"still_y", &O::still_y, {1, 8, "frames"}, kFileOnly, "still frames to rejoin (<= history_x)"},
      {"colour", &O::colour, kBool, kFileOnly, "compare colour, not luma"},
      // 8-bit images: differences are grey levels 0..255.
      {"delta1", &O::delta1, {1, 255, "grey levels"}, kRuntime,
       "still when the frame difference is below this"},
      {"delta2", &O::delta2, {0, 254, "grey levels"}, kRuntime,
       "moving when the background difference is above this"},
      {"subsample", &O::subsample, {1, 8, "pixels"}, kFileOnly, "process every n-th pixel"},
      {"max_run_px", &O::max_run_px, {0, kMaxImagePx, "pixels"}, kFileOnly,
       "longest row gap the run fill closes"},
      {"region_pad_px", &O::region_pad_px, {0, 1024, "pixels"}, kFileOnly,
       "padding around moving regions"},
      {"min_region_pixels", &O::min_region_pixels, {1, 1e6, "subsampled pixels"}, kRuntime,
       "smallest moving region"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<ColourFilterOptions>>& OptionFieldsOf() {
  using O = ColourFilterOptions;
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"grey_world", &O::grey_world, kBool, kRuntime,
       "correct the illumination colour (grey world)"},
      {"grey_world_step_px", &O::grey_world_step_px, {1, 256, "pixels"}, kFileOnly,
       "grey-world sample grid step"},
      // A weight of the newest frame in a moving average.
      {"grey_world_smoothing", &O::grey_world_smoothing, {0, 1, "", true}, kFileOnly,
       "weight of the newest frame"},
      // Illumination colour casts beyond 8x per channel are not lighting.
      {"max_gain", &O::max_gain, {1, 8, ""}, kRuntime, "largest grey-world gain"},
      {"lut_rebuild_change", &O::lut_rebuild_change, {0, 1, ""}, kFileOnly,
       "gain change (fraction) that rebuilds the table"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<BlobFilterOptions>>& OptionFieldsOf() {
  using O = BlobFilterOptions;
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"eight_connected", &O::eight_connected, kBool, kFileOnly, "8- (not 4-) connected"},
      {"fill_rows", &O::fill_rows, kBool, kFileOnly, "fill rows before measuring"},
      {"subpixel", &O::subpixel, kBool, kFileOnly, "subpixel disc-edge centroids"},
      {"min_area", &O::min_area, {1, kMaxImageArea, "pixels"}, kRuntime,
       "smallest blob (<= max_area)"},
      {"max_area", &O::max_area, {1, kMaxImageArea, "pixels"}, kRuntime,
       "largest blob (>= min_area)"},
      // Ratios of areas.
      {"min_roundness", &O::min_roundness, {0, 1, ""}, kRuntime, "roundness gate"},
      {"min_fill", &O::min_fill, {0, 1, ""}, kRuntime, "fill gate, labelled pixels / area"},
      {"max_blobs_per_marker", &O::max_blobs_per_marker, {1, 1000, "blobs"}, kFileOnly,
       "largest blobs kept per marker"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<FrontEndOptions>>& OptionFieldsOf() {
  using O = FrontEndOptions;
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"use_motion_filter", &O::use_motion_filter, kBool, kRuntime,
       "search moving regions (false: only around predictions)"},
      {"window_px", &O::window_px, {1, kMaxImagePx, "pixels"}, kRuntime,
       "search window half-size around a predicted marker"},
      // Up to once in ~4.6 hours at 60 Hz; 0: only when lost.
      {"full_scan_every", &O::full_scan_every, {0, 1e6, "frames"}, kRuntime,
       "search the whole image every n-th frame (0: only when lost)"},
      {"regrow_cut_blobs", &O::regrow_cut_blobs, kBool, kFileOnly,
       "regrow blobs cut by a window"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<CorrespondenceOptions>>& OptionFieldsOf() {
  using O = CorrespondenceOptions;
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"max_epipolar_px", &O::max_epipolar_px, {0, kMaxGatePx, "pixels", true}, kRuntime,
       "epipolar distance gate"},
      {"max_reprojection_px", &O::max_reprojection_px, {0, kMaxGatePx, "pixels", true}, kRuntime,
       "third-camera reprojection gate"},
      {"ambiguity_margin_px", &O::ambiguity_margin_px, {0, kMaxGatePx, "pixels"}, kFileOnly,
       "cost margin that flags a match ambiguous"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<TriangulationOptions>>& OptionFieldsOf() {
  using O = TriangulationOptions;
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"max_reprojection_px", &O::max_reprojection_px, {0, kMaxGatePx, "pixels", true}, kRuntime,
       "outlier view gate"},
      // Tracking happens in a room: nothing is 100 m in front of a camera.
      {"min_depth_m", &O::min_depth_m, {0, 100, "m"}, kFileOnly, "nearest point to a camera"},
      // Levenberg-Marquardt converges in a handful; 100 bounds the frame time.
      {"max_iterations", &O::max_iterations, {0, 100, "iterations"}, kFileOnly,
       "refinement iterations after DLT"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<RigidBodyOptions>>& OptionFieldsOf() {
  using O = RigidBodyOptions;
  // Marker layouts are hand-held or head-worn, some 10 cm across: a residual
  // or tolerance of 10 cm fits any layout, so it is the largest meaningful.
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"max_rms_m", &O::max_rms_m, {0, 0.1, "m", true}, kRuntime,
       "largest rigid-body fit residual"},
      {"distance_tolerance_m", &O::distance_tolerance_m, {0, 0.1, "m", true}, kFileOnly,
       "inter-marker distance tolerance"},
      {"max_missing", &O::max_missing, {0, 1000, "markers"}, kFileOnly,
       "body markers that may be missing"},
      {"min_off_axis_m", &O::min_off_axis_m, {0, 0.1, "m", true}, kFileOnly,
       "markers' least RMS distance from their common line"},
  };
  // clang-format on
  return f;
}

template <>
const std::vector<OptionField<FilterOptions>>& OptionFieldsOf() {
  using O = FilterOptions;
  // Tracked objects are worn or hand-held in a room: speeds below 100 m/s
  // and 100 rad/s. Process densities: q (m/s^2)^2/Hz lets the velocity move
  // by sqrt(q dt) per frame, so 1e4 is ~18 m/s per 30 Hz frame, more than
  // any such object; the angular 1e6 is ~180 rad/s per frame. Sigmas: a
  // micrometre (microradian) is below any camera's resolution, a metre
  // (radian) of noise means nothing is measured. These bounds also keep
  // every square and product of the Kalman update finite and its innovation
  // variance positive. Rates in Hz: 1 kHz is the fastest source.
  // clang-format off
  static const std::vector<OptionField<O>> f = {
      {"kalman_accel_psd", &O::kalman_accel_psd, {1e-12, 1e4, "(m/s^2)^2/Hz"}, kRuntime,
       "Kalman white-acceleration density"},
      {"kalman_measurement_sigma_m", &O::kalman_measurement_sigma_m, {1e-6, 1, "m"}, kRuntime,
       "Kalman position measurement sigma"},
      {"kalman_initial_velocity_sigma_mps", &O::kalman_initial_velocity_sigma_mps,
       {1e-3, 100, "m/s"}, kFileOnly, "Kalman initial velocity sigma"},
      {"kalman_angular_accel_psd", &O::kalman_angular_accel_psd,
       {1e-12, 1e6, "(rad/s^2)^2/Hz"}, kFileOnly, "Kalman angular-acceleration density"},
      {"kalman_orientation_sigma_rad", &O::kalman_orientation_sigma_rad, {1e-6, 1, "rad"},
       kRuntime, "Kalman orientation measurement sigma"},
      {"kalman_initial_angular_velocity_sigma_rps", &O::kalman_initial_angular_velocity_sigma_rps,
       {1e-3, 100, "rad/s"}, kFileOnly, "Kalman initial angular velocity sigma"},
      {"adaptive_gain", &O::adaptive_gain, kBool, kRuntime, "Kalman manoeuvre adaptation on/off"},
      {"max_adaptive_gain", &O::max_adaptive_gain, {1, 1e6, ""}, kFileOnly,
       "largest process-noise scale"},
      {"adaptive_frames", &O::adaptive_frames, {1, 1000, "frames"}, kFileOnly,
       "frames the NIS is averaged over"},
      {"adaptive_threshold", &O::adaptive_threshold, {1, 100, ""}, kFileOnly,
       "NIS / expectation that scales the noise"},
      {"one_euro_min_cutoff_hz", &O::one_euro_min_cutoff_hz, {1e-3, 1000, "Hz"}, kRuntime,
       "1-euro cutoff at rest"},
      {"one_euro_beta", &O::one_euro_beta, {0, 1e4, "Hz s/m"}, kRuntime,
       "1-euro cutoff per m/s"},
      {"one_euro_d_cutoff_hz", &O::one_euro_d_cutoff_hz, {1e-3, 1000, "Hz"}, kFileOnly,
       "1-euro speed-estimate cutoff"},
      {"orientation_min_cutoff_hz", &O::orientation_min_cutoff_hz, {1e-3, 1000, "Hz"}, kFileOnly,
       "1-euro orientation cutoff at rest"},
      {"orientation_beta", &O::orientation_beta, {0, 1e4, "Hz s/rad"}, kFileOnly,
       "1-euro orientation cutoff per rad/s"},
      {"orientation_d_cutoff_hz", &O::orientation_d_cutoff_hz, {1e-3, 1000, "Hz"}, kFileOnly,
       "1-euro angular-rate cutoff"},
      // A millisecond is one frame at the fastest source; after a minute
      // without a measurement the state is stale.
      {"reset_gap_s", &O::reset_gap_s, {1e-3, 60, "s"}, kRuntime,
       "restart the filter after a gap"},
  };
  // clang-format on
  return f;
}

namespace {

// One run-time parameter.
struct Def {
  std::string key;
  std::string help;
  std::function<std::string(const TrackerOptions&)> get;
  std::function<Status(const std::string& value, TrackerOptions*)> set;
};

// Parses `value` as YAML, like the config file ("expected a number");
// *out is unchanged on failure.
template <typename T>
Status Parse(const std::string& key, const std::string& value, T* out) {
  const char* expected = std::is_same_v<T, bool>       ? "true or false"
                         : std::is_integral_v<T>       ? "an integer"
                         : std::is_floating_point_v<T> ? "a number"
                                                       : "a string";
  T v{};
  try {
    const YAML::Node n = YAML::Load(value);
    if (!n.IsScalar()) throw YAML::Exception(YAML::Mark(), "not a scalar");
    v = n.as<T>();
  } catch (const YAML::Exception&) {
    return InvalidArgument(key + " = '" + value + "': expected " + expected);
  }
  if constexpr (std::is_floating_point_v<T>)
    if (!std::isfinite(v)) return InvalidArgument(key + " = '" + value + "': must be finite");
  *out = v;
  return OkStatus();
}

// The run-time rows of S's table, for the section `section(options)`.
template <typename S>
void AddDefs(const std::string& prefix, std::function<S*(TrackerOptions*)> section,
             std::vector<Def>* out) {
  for (const OptionField<S>& f : OptionFieldsOf<S>()) {
    if (!f.runtime) continue;
    Def d;
    d.key = prefix + f.key;
    d.help = f.help;
    if (f.Numeric()) d.help += ", " + f.range.Text();
    d.get = [section, m = f.member](const TrackerOptions& o) {
      const S* s = section(const_cast<TrackerOptions*>(&o));
      return std::visit([s](auto p) { return OptionText(s->*p); }, m);
    };
    d.set = [section, m = f.member, key = d.key](const std::string& value, TrackerOptions* o) {
      S* s = section(o);
      return std::visit([&](auto p) { return Parse(key, value, &(s->*p)); }, m);
    };
    out->push_back(std::move(d));
  }
}

std::vector<Def> Defs(const TrackerOptions& options) {
  std::vector<Def> d;
  AddDefs<MotionFilterOptions>(
      "pipeline.motion.", [](TrackerOptions* o) { return &o->front_end.motion; }, &d);
  AddDefs<ColourFilterOptions>(
      "pipeline.colour.", [](TrackerOptions* o) { return &o->front_end.colour; }, &d);
  AddDefs<BlobFilterOptions>(
      "pipeline.blobs.", [](TrackerOptions* o) { return &o->front_end.blobs; }, &d);
  AddDefs<FrontEndOptions>(
      "pipeline.front_end.", [](TrackerOptions* o) { return &o->front_end; }, &d);
  AddDefs<CorrespondenceOptions>(
      "pipeline.correspondence.", [](TrackerOptions* o) { return &o->correspondence; }, &d);
  AddDefs<TriangulationOptions>(
      "pipeline.triangulation.", [](TrackerOptions* o) { return &o->triangulation; }, &d);
  AddDefs<RigidBodyOptions>(
      "pipeline.rigid_body.", [](TrackerOptions* o) { return &o->rigid_body; }, &d);
  // Per object: the pose filter. Objects are addressed by name.
  for (size_t i = 0; i < options.objects.size(); ++i) {
    const std::string p = "objects." + options.objects[i].name + ".filter.";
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
    AddDefs<FilterOptions>(
        p, [i](TrackerOptions* o) { return &o->objects[i].filter; }, &d);
  }
  return d;
}

}  // namespace

Status CheckTrackerRanges(const TrackerOptions& options) {
  CVBAR_RETURN_IF_ERROR(ForEachPipelineSection(
      options,
      [](const std::string& where, const auto& s) { return CheckOptionFields(where, s); }));
  for (size_t i = 0; i < options.objects.size(); ++i)
    CVBAR_RETURN_IF_ERROR(
        CheckOptionFields("objects[" + std::to_string(i) + "].filter", options.objects[i].filter));
  return OkStatus();
}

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
