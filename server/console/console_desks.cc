// The console's calibration routes: the camera calibration desk
// (calib_desk.h: board views from a live camera, then Zhang in a worker) and
// the canvas calibration desk (canvas_desk.h: the projector pattern sequence
// in a worker). Both answer at once; progress comes in the state message.
#include "server/console/calib_desk.h"
#include "server/console/canvas_desk.h"
#include "server/console/console.h"
#include "server/console/json_reader.h"

namespace cvbar {

namespace {

constexpr size_t kMaxPathChars = 4096;

HttpResponse Png(Result<std::string> png) {
  if (!png.ok())
    return JsonError(png.status().code() == StatusCode::kInvalidArgument ? 400 : 409,
                     png.status().message());
  return HttpResponse{200, "image/png", std::move(png).value(), {}};
}

HttpResponse Answer(const Status& s, const std::string& state_json) {
  if (!s.ok()) return JsonError(s.code() == StatusCode::kInvalidArgument ? 400 : 409, s.message());
  return JsonResponse(200, state_json);
}

}  // namespace

void Console::RegisterDeskRoutes() {
  ConsoleServer& s = *server_;
  const int cameras = static_cast<int>(setup_.rig.cameras.size());

  s.Route("POST", "/api/calib/start", Role::kControl,
          [this, cameras](const HttpRequest& r, Reply reply) {
            Result<JsonValue> body = ParseJson(r.body);
            if (!body.ok()) return reply(JsonError(400, body.status().message()));
            Result<int> camera = body->GetInt("camera", 0, cameras - 1);
            if (!camera.ok()) return reply(JsonError(400, camera.status().message()));
            Result<int> views = body->GetIntOr("views", 1, 1000, 15);
            if (!views.ok()) return reply(JsonError(400, views.status().message()));
            const CameraModel& cam = setup_.rig.cameras[*camera];
            Status started = calib_->Start(*camera, *views, cv::Size(cam.width, cam.height));
            if (started.ok()) calib_camera_.store(*camera);
            reply(Answer(started, calib_->StateJson()));
          });
  s.Route("POST", "/api/calib/run", Role::kControl, [this](const HttpRequest&, Reply reply) {
    Status run = calib_->Run();
    if (run.ok()) calib_camera_.store(-1);  // no more frames needed
    reply(Answer(run, calib_->StateJson()));
  });
  s.Route("POST", "/api/calib/accept", Role::kControl, [this](const HttpRequest&, Reply reply) {
    Result<std::string> written = calib_->Accept();  // one small YAML file
    reply(Answer(written.status(), calib_->StateJson()));
  });
  s.Route("POST", "/api/calib/discard", Role::kControl, [this](const HttpRequest&, Reply reply) {
    calib_->Discard();
    calib_camera_.store(-1);
    reply(JsonResponse(200, calib_->StateJson()));
  });
  s.Route("GET", "/api/calib/report.png", Role::kRead,
          [this](const HttpRequest&, Reply reply) { reply(Png(calib_->ReportPng())); });

  s.Route("POST", "/api/canvas/start", Role::kControl, [this](const HttpRequest& r, Reply reply) {
    Result<JsonValue> body = ParseJson(r.body.empty() ? "{}" : r.body);
    if (!body.ok()) return reply(JsonError(400, body.status().message()));
    Result<std::string> folder = body->GetStringOr("folder", kMaxPathChars, "");
    if (!folder.ok()) return reply(JsonError(400, folder.status().message()));
    Result<std::string> rig = body->GetStringOr("camera_rig", kMaxPathChars, "");
    if (!rig.ok()) return reply(JsonError(400, rig.status().message()));
    // No folder: the simulated two-projector canvas (as cvbar-calib canvas --simulate).
    Status started =
        folder->empty() ? canvas_->StartSimulated() : canvas_->StartFromPatterns(*folder, *rig);
    reply(Answer(started, canvas_->StateJson()));
  });
  s.Route("POST", "/api/canvas/accept", Role::kControl, [this](const HttpRequest&, Reply reply) {
    // Tens of MB: written off the io thread. The state after the write (two
    // arguments of one call would be evaluated in either order).
    Background([this, reply] {
      const Status accepted = canvas_->Accept();
      reply(Answer(accepted, canvas_->StateJson()));
    });
  });
  s.Route("POST", "/api/canvas/discard", Role::kControl, [this](const HttpRequest&, Reply reply) {
    canvas_->Discard();
    reply(JsonResponse(200, canvas_->StateJson()));
  });
  s.Route("GET", "/api/canvas/usable.png", Role::kRead,
          [this](const HttpRequest&, Reply reply) { reply(Png(canvas_->UsablePng())); });
  s.Route("GET", "/api/canvas/displacement.png", Role::kRead,
          [this](const HttpRequest& r, Reply reply) {
            auto it = r.query.find("projector");
            const std::string p = it == r.query.end() ? "0" : it->second;
            char* end = nullptr;
            const long projector = std::strtol(p.c_str(), &end, 10);
            if (p.empty() || *end != '\0' || projector < 0 || projector > 64)
              return reply(JsonError(
                  400, "projector: must be an integer in [0, 64], not '" + p.substr(0, 16) + "'"));
            reply(Png(canvas_->DisplacementPng(static_cast<int>(projector))));
          });
}

}  // namespace cvbar
