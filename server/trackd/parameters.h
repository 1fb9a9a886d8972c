// Run-time tracking parameters: the options of the config file that an
// operator may change while the daemon runs (cvbar-pose set KEY VALUE), by
// their config-file path:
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
#include <vector>

#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/vision/tracker.h"

namespace cvbar {

// Every parameter with its value in `options`, in a fixed order.
std::vector<Parameter> ListTrackerParameters(const TrackerOptions& options);
// Sets `key` in *options and checks the result; *options is unchanged on
// failure. NOT_FOUND: "no parameter 'x' (cvbar-pose params lists them)";
// INVALID_ARGUMENT: "pipeline.motion.delta1 = 300: pipeline.motion.delta1:
// must be in [1, 255]" (the value's type, or the config check's message).
// On success *out (when given) is the parameter as now set.
Status SetTrackerParameter(const std::string& key, const std::string& value,
                           TrackerOptions* options, Parameter* out = nullptr);

}  // namespace cvbar
