// The console's HTTP routes (console.h): every field of a request is
// checked here, where it is read, and a bad one gets 400 with one line
// naming it; a control action with a read token gets 403 from the server.

#include <algorithm>
#include <cstdlib>

#include "server/base/json.h"
#include "server/console/console.h"
#include "server/console/console_http.h"
#include "server/console/json_reader.h"

namespace cvbar {

namespace {

constexpr size_t kMaxNameChars = 128;

std::string ColourJson(const std::string& marker, const MarkerColour& c) {
  JsonWriter w;
  w.BeginObject();
  if (!marker.empty()) w.Key("marker").String(marker);
  w.Key("hue_min").Double(c.hue_min, "%.2f").Key("hue_max").Double(c.hue_max, "%.2f");
  w.Key("sat_min").Double(c.sat_min, "%.2f").Key("val_min").Double(c.val_min, "%.2f");
  w.EndObject();
  return w.str();
}

// The image rectangle of a teach body, inside a width x height image.
Status ParseRect(const JsonValue& body, int width, int height, cv::Rect* rect) {
  CVBAR_ASSIGN_OR_RETURN(rect->x, body.GetInt("x", 0, width - 1));
  CVBAR_ASSIGN_OR_RETURN(rect->y, body.GetInt("y", 0, height - 1));
  CVBAR_ASSIGN_OR_RETURN(rect->width, body.GetInt("width", 1, width - rect->x));
  CVBAR_ASSIGN_OR_RETURN(rect->height, body.GetInt("height", 1, height - rect->y));
  return OkStatus();
}

}  // namespace

int HttpStatusOf(const Status& s) {
  switch (s.code()) {
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange:
      return 400;
    case StatusCode::kNotFound:
      return 404;
    case StatusCode::kPermissionDenied:
      return 403;
    case StatusCode::kFailedPrecondition:
      return 409;
    case StatusCode::kResourceExhausted:
      return 429;
    case StatusCode::kUnavailable:
      return 503;
    default:
      return 500;
  }
}

HttpResponse ErrorOf(const Status& s) { return JsonError(HttpStatusOf(s), s.message()); }

// A query parameter as an integer in [min, max]; errors name it.
Result<int> QueryInt(const HttpRequest& r, const std::string& key, int min, int max,
                     std::optional<int> fallback) {
  auto it = r.query.find(key);
  if (it == r.query.end()) {
    if (fallback) return *fallback;
    return InvalidArgument(key + ": missing");
  }
  char* end = nullptr;
  const long v = std::strtol(it->second.c_str(), &end, 10);
  if (it->second.empty() || *end != '\0' || v < min || v > max)
    return InvalidArgument(key + ": must be an integer in [" + std::to_string(min) + ", " +
                           std::to_string(max) + "], not '" + it->second.substr(0, 32) + "'");
  return static_cast<int>(v);
}

Result<double> QueryNumber(const HttpRequest& r, const std::string& key, double min, double max) {
  auto it = r.query.find(key);
  if (it == r.query.end()) return InvalidArgument(key + ": missing");
  char* end = nullptr;
  const double v = std::strtod(it->second.c_str(), &end);
  if (it->second.empty() || *end != '\0' || !(v >= min && v <= max))
    return InvalidArgument(key + ": must be a number in [" + std::to_string(min) + ", " +
                           std::to_string(max) + "], not '" + it->second.substr(0, 32) + "'");
  return v;
}

void Console::RegisterRoutes() {
  ConsoleServer& s = *server_;
  const int cameras = static_cast<int>(setup_.rig.cameras.size());

  s.Route("GET", "/api/info", Role::kRead, [this](const HttpRequest& r, Reply reply) {
    Interest();
    reply(JsonResponse(200, InfoJson(r.role)));
  });

  s.Route("GET", "/api/camera.jpg", Role::kRead,
          [this, cameras](const HttpRequest& r, Reply reply) {
            Interest();
            Result<int> camera = QueryInt(r, "camera", 0, cameras - 1);
            if (!camera.ok()) return reply(ErrorOf(camera.status()));
            std::shared_ptr<const ConsoleFrame> frame = LatestImages();
            if (!frame) return reply(JsonError(503, "no camera image yet; ask again in a moment"));
            JsonWriter item;
            item.BeginObject().Key("camera").Int(*camera);
            for (const char* key : {"view", "colour"}) {
              auto it = r.query.find(key);
              if (it != r.query.end()) item.Key(key).String(it->second);
            }
            auto blobs = r.query.find("blobs");
            item.Key("blobs").Bool(blobs != r.query.end() && blobs->second == "1").EndObject();
            Result<JsonValue> json = ParseJson(item.str());
            if (!json.ok()) return reply(ErrorOf(json.status()));
            Result<ViewSpec> spec = ParseViewSpec(*json, "query", frame->colours, cameras);
            if (!spec.ok()) return reply(ErrorOf(spec.status()));
            const CameraSample& sample = frame->cameras[*camera];
            if (sample.image.empty())
              return reply(JsonError(503, "camera: no image in the last frame"));
            HttpResponse out{
                200,
                "image/jpeg",
                EncodeJpeg(DrawCameraView(sample, *spec, frame->colours), options_.jpeg_quality),
                {}};
            reply(std::move(out));
          });

  s.Route("GET", "/api/params", Role::kRead, [this](const HttpRequest&, Reply reply) {
    JsonWriter w;
    w.BeginArray();
    for (const Parameter& p : service_->ListParameters()) {
      w.BeginObject().Key("key").String(p.key).Key("value").String(p.value);
      w.Key("help").String(p.help).EndObject();
    }
    w.EndArray();
    reply(JsonResponse(200, w.str()));
  });

  s.Route("POST", "/api/set", Role::kControl, [this](const HttpRequest& r, Reply reply) {
    Result<JsonValue> body = ParseJson(r.body);
    if (!body.ok()) return reply(ErrorOf(body.status()));
    Result<std::string> key = body->GetString("key", kMaxNameChars);
    if (!key.ok()) return reply(ErrorOf(key.status()));
    Result<std::string> value = body->GetString("value", kMaxNameChars);
    if (!value.ok()) return reply(ErrorOf(value.status()));
    Result<Parameter> now = service_->SetParameter(*key, *value);
    if (!now.ok()) return reply(ErrorOf(now.status()));
    JsonWriter w;
    w.BeginObject().Key("key").String(now->key).Key("value").String(now->value).EndObject();
    reply(JsonResponse(200, w.str()));
  });

  s.Route("POST", "/api/teach/preview", Role::kRead,
          [this, cameras](const HttpRequest& r, Reply reply) {
            Interest();
            Result<JsonValue> body = ParseJson(r.body);
            if (!body.ok()) return reply(ErrorOf(body.status()));
            Result<int> camera = body->GetInt("camera", 0, cameras - 1);
            if (!camera.ok()) return reply(ErrorOf(camera.status()));
            std::shared_ptr<const ConsoleFrame> frame = LatestImages();
            if (!frame || frame->cameras[*camera].image.empty())
              return reply(JsonError(503, "no camera image yet; ask again in a moment"));
            const CameraSample& sample = frame->cameras[*camera];
            cv::Rect rect;
            Status s = ParseRect(*body, sample.image.cols, sample.image.rows, &rect);
            if (!s.ok()) return reply(ErrorOf(s));
            Result<MarkerColour> fit = FitMarkerColour(sample.image, rect, "preview", sample.gains);
            if (!fit.ok()) return reply(ErrorOf(fit.status()));
            reply(JsonResponse(200, ColourJson("", *fit)));
          });

  s.Route("POST", "/api/teach", Role::kControl, [this, cameras](const HttpRequest& r, Reply reply) {
    Result<JsonValue> body = ParseJson(r.body);
    if (!body.ok()) return reply(ErrorOf(body.status()));
    TeachRequest t;
    Result<int> camera = body->GetInt("camera", 0, cameras - 1);
    if (!camera.ok()) return reply(ErrorOf(camera.status()));
    t.camera = *camera;
    const CameraModel& cam = setup_.rig.cameras[t.camera];
    cv::Rect rect;
    if (Status s = ParseRect(*body, cam.width, cam.height, &rect); !s.ok())
      return reply(ErrorOf(s));
    t.x = rect.x, t.y = rect.y, t.width = rect.width, t.height = rect.height;
    Result<std::string> marker = body->GetString("marker", kMaxNameChars);
    if (!marker.ok()) return reply(ErrorOf(marker.status()));
    t.marker = *marker;
    // The box the preview fitted on the frame the operator clicked, if given.
    if (const JsonValue* box = body->Find("box")) {
      Result<MarkerColour> c = ParseColourBox(*box, "box");
      if (!c.ok()) return reply(ErrorOf(c.status()));
      t.hue_min = c->hue_min, t.hue_max = c->hue_max, t.sat_min = c->sat_min;
      t.val_min = c->val_min;
      t.fitted = true;
    }
    service_->Teach(t, [reply](Result<TeachResult> result) {
      if (!result.ok()) return reply(ErrorOf(result.status()));
      MarkerColour c;
      c.hue_min = result->hue_min, c.hue_max = result->hue_max;
      c.sat_min = result->sat_min, c.val_min = result->val_min;
      reply(JsonResponse(200, ColourJson(result->marker, c)));
    });
  });

  s.Route("GET", "/api/epipolar", Role::kRead, [this, cameras](const HttpRequest& r, Reply reply) {
    Result<int> camera = QueryInt(r, "camera", 0, cameras - 1);
    if (!camera.ok()) return reply(ErrorOf(camera.status()));
    const CameraModel& a = setup_.rig.cameras[*camera];
    Result<double> x = QueryNumber(r, "x", 0, a.width);
    if (!x.ok()) return reply(ErrorOf(x.status()));
    Result<double> y = QueryNumber(r, "y", 0, a.height);
    if (!y.ok()) return reply(ErrorOf(y.status()));
    const Eigen::Vector2d ideal = a.UndistortPixel({*x, *y});
    // The ray through the pixel, for the curve the line becomes under the
    // other camera's distortion: points at depths 0.2 .. 6 m.
    const Eigen::Vector3d dir_cam = a.K.inverse() * Eigen::Vector3d(ideal.x(), ideal.y(), 1.0);
    const Rigid3d world_from_a = a.camera_from_world.Inverse();
    JsonWriter w;
    w.BeginObject().Key("lines").BeginArray();
    for (int j = 0; j < cameras; ++j) {
      if (j == *camera) continue;
      const CameraModel& b = setup_.rig.cameras[j];
      const Eigen::Vector3d l = FundamentalMatrix(a, b) * Eigen::Vector3d(ideal.x(), ideal.y(), 1);
      w.BeginObject().Key("camera").Int(j);
      w.Key("a").Number(l.x()).Key("b").Number(l.y()).Key("c").Number(l.z());
      w.Key("points").BeginArray();
      for (int k = 0; k <= 48; ++k) {
        const double depth = 0.2 * std::pow(30.0, k / 48.0);
        Eigen::Vector2d px;
        if (!b.Project(world_from_a * (dir_cam * depth), &px)) continue;
        w.BeginArray().Double(px.x(), "%.2f").Double(px.y(), "%.2f").EndArray();
      }
      w.EndArray().EndObject();
    }
    w.EndArray().EndObject();
    reply(JsonResponse(200, w.str()));
  });
}

}  // namespace cvbar
