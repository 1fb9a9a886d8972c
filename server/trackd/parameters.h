// The tracking options of the config file, declared once, and the run-time
// parameters an operator may change while the daemon runs (cvbar-pose set
// KEY VALUE).
//
// One table. Every boolean and numeric option of the pipeline stages
// (pipeline.motion, .colour, .blobs, .front_end, .correspondence,
// .triangulation, .rigid_body) and of each object's pose filter
// (objects[].filter) is one row of the table in parameters.cc: its key, the
// member it lives in, its unit and physically meaningful range, whether it
// may be changed at run time, and a help line. From that row come
//   - the config file's reading of the field (ReadOptionFields,
//     server/trackd/yaml_fields.h),
//   - its range check (CheckTrackerRanges), which CheckTrackerOptions runs
//     for the config file and for SetParameter alike, so the two cannot
//     drift apart (the stages' own Check() then adds the relations between
//     fields: still_y <= history_x, min_area <= max_area),
//   - the run-time parameter (ListTrackerParameters, SetTrackerParameter)
//     with the range in its help line.
// The ranges are what the physics allows, not what the code survives: a
// measurement sigma of a metre already says the marker is not measured at
// all, while one of 1e200, squared, is infinite and turned every pose into
// NaN. The reason for each range is written beside it.
//
// Run-time parameters, by their config-file path:
//
//   pipeline.motion.delta1            pipeline.blobs.min_area
//   pipeline.correspondence.max_epipolar_px
//   objects.<name>.filter.kalman_accel_psd   (one set per object)
//
// A value is parsed as the config file parses it (YAML: "12", "0.5",
// "true") and the changed options go through the config file's checks
// (CheckTrackerOptions), so the rules and the messages are the same. Changes
// are not written back to the config file.
//
//   TrackerOptions o = current;
//   CVBAR_RETURN_IF_ERROR(SetTrackerParameter("pipeline.blobs.min_area", "20", &o));
#pragma once

#include <string>
#include <type_traits>
#include <vector>

#include "server/base/option_table.h"
#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/vision/tracker.h"

namespace cvbar {

// The tables (server/base/option_table.h), one per section struct, defined
// in parameters.cc; the config file reads them with ReadOptionFields
// (server/trackd/yaml_fields.h). FilterOptions: all but kind; FrontEndOptions:
// its own fields, not the stages inside.
template <>
const std::vector<OptionField<MotionFilterOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<ColourFilterOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<BlobFilterOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<FrontEndOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<CorrespondenceOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<TriangulationOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<RigidBodyOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<FilterOptions>>& OptionFieldsOf();

// Calls fn(config path, section) for each pipeline section of t that has a
// table, in the config file's order ("pipeline.motion", t.front_end.motion),
// ..., ("pipeline.rigid_body", t.rigid_body); stops at the first error fn
// returns. The objects' filters are not among them (one per object). t is a
// TrackerOptions or a const one; the sections are as const as t.
template <typename Tracker, typename Fn>
Status ForEachPipelineSection(Tracker& t, Fn fn) {
  static_assert(std::is_same_v<std::remove_const_t<Tracker>, TrackerOptions>);
  auto& fe = t.front_end;
  CVBAR_RETURN_IF_ERROR(fn("pipeline.motion", fe.motion));
  CVBAR_RETURN_IF_ERROR(fn("pipeline.colour", fe.colour));
  CVBAR_RETURN_IF_ERROR(fn("pipeline.blobs", fe.blobs));
  CVBAR_RETURN_IF_ERROR(fn("pipeline.front_end", fe));
  CVBAR_RETURN_IF_ERROR(fn("pipeline.correspondence", t.correspondence));
  CVBAR_RETURN_IF_ERROR(fn("pipeline.triangulation", t.triangulation));
  return fn("pipeline.rigid_body", t.rigid_body);
}

// Every numeric field of the table against its range; names the first one
// outside, by its config path: "pipeline.motion.delta1: must be in [1, 255]
// grey levels, not 300", "objects[0].filter.kalman_measurement_sigma_m: must
// be in [1e-06, 1] m, not 1e+200".
Status CheckTrackerRanges(const TrackerOptions& options);

// Every run-time parameter with its value in `options`, in a fixed order.
std::vector<Parameter> ListTrackerParameters(const TrackerOptions& options);
// Sets `key` in *options and checks the result; *options is unchanged on
// failure. NOT_FOUND: "no parameter 'x' (cvbar-pose params lists them)";
// INVALID_ARGUMENT: "pipeline.motion.delta1 = '300': pipeline.motion.delta1:
// must be in [1, 255] grey levels, not 300" (the value's type, or the config
// check's message). On success *out (when given) is the parameter as now set.
Status SetTrackerParameter(const std::string& key, const std::string& value,
                           TrackerOptions* options, Parameter* out = nullptr);

}  // namespace cvbar
