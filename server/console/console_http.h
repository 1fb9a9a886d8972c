// Helpers the console's route files share (console_api.cc,
// console_cameras.cc, console_desks.cc): a Status as an HTTP answer, and
// query parameters read with their range checked where they are read.
#pragma once

#include <optional>
#include <string>

#include "server/base/status.h"
#include "server/console/http_server.h"

namespace cvbar {

// INVALID_ARGUMENT, OUT_OF_RANGE 400; NOT_FOUND 404; PERMISSION_DENIED 403;
// FAILED_PRECONDITION 409; RESOURCE_EXHAUSTED 429; UNAVAILABLE 503; else 500.
int HttpStatusOf(const Status& s);
HttpResponse ErrorOf(const Status& s);  // JsonError(HttpStatusOf(s), s.message())

// ?key= as an integer in [min, max] (fallback when absent, if given);
// "camera: must be an integer in [0, 1], not '7'".
Result<int> QueryInt(const HttpRequest& r, const std::string& key, int min, int max,
                     std::optional<int> fallback = std::nullopt);
// ?key= as a number in [min, max].
Result<double> QueryNumber(const HttpRequest& r, const std::string& key, double min, double max);

}  // namespace cvbar
