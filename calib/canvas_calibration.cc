// `cvbar-calib canvas`, the whole command: patterns, simulated captures,
// decoding, maps, report and file (the steps are canvas_patterns.cc,
// canvas_decode.cc, canvas_maps.cc, canvas_report.cc).
#include "calib/canvas_calibration.h"

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "server/sim/canvas_rig.h"

namespace cvbar {

Status CanvasCommandOptions::Check() const {
  if (captures.empty())
    return InvalidArgument("--captures: required (with --simulate: where to write them)");
  if (!simulate && camera.empty()) return InvalidArgument("--camera: required with real captures");
  if (projectors < 1 || projectors > 16) return InvalidArgument("--projectors: must be in [1, 16]");
  if (simulate && projectors > 4)
    return InvalidArgument("--projectors: the simulated rig has at most 4");
  PatternSet set;
  set.width = projector_size.width;
  set.height = projector_size.height;
  if (Status s = set.Check(); !s.ok()) return InvalidArgument("--projector-size: " + s.message());
  if (out.empty()) return InvalidArgument("--out: required");
  if (canvas.pixels_per_metre != 0 &&
      !(canvas.pixels_per_metre >= 10 && canvas.pixels_per_metre <= 10000))
    return InvalidArgument("--pixels-per-metre: must be 0 (auto) or in [10, 10000]");
  return OkStatus();
}

Result<CanvasRun> CalibrateCanvas(const CanvasCommandOptions& o,
                                  const std::function<void(const std::string&)>& progress,
                                  const CanvasStepFn& step) {
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  PatternSet set;
  set.width = o.projector_size.width;
  set.height = o.projector_size.height;
  CVBAR_RETURN_IF_ERROR(set.Check());
  const int pattern_count = static_cast<int>(set.Names().size());
  const int steps = (o.simulate ? o.projectors * pattern_count : 0) + 3 * o.projectors;
  int done = 0;
  auto stepped = [&](const char* stage) {
    ++done;
    return !step || step(done, steps, stage);
  };
  const Status cancelled(StatusCode::kCancelled, "canvas: cancelled");
  if (!o.patterns_out.empty()) {
    CVBAR_RETURN_IF_ERROR(WritePatterns(set, o.patterns_out));
    say("wrote " + std::to_string(pattern_count) + " patterns to " + o.patterns_out);
  }
  std::string camera_path = o.camera, camera_name = o.camera_name;
  if (o.simulate) {
    CanvasRigOptions ro;
    ro.camera_width = o.sim_camera_size.width;
    ro.camera_height = o.sim_camera_size.height;
    ro.projector_width = set.width;
    ro.projector_height = set.height;
    ro.projectors = o.projectors;
    CVBAR_RETURN_IF_ERROR(ro.Check());
    say("simulating the projector rig");
    CanvasRig rig(ro);
    std::error_code ec;
    std::filesystem::create_directories(o.captures, ec);
    if (ec) return Unavailable(o.captures + ": cannot create the folder: " + ec.message());
    const std::vector<std::string> names = set.Names();
    const std::vector<cv::Mat> images = set.Images();
    for (int p = 0; p < o.projectors; ++p) {
      say("rendering " + std::to_string(names.size()) + " captures of projector " +
          std::to_string(p));
      for (size_t k = 0; k < names.size(); ++k) {
        const std::string path =
            (std::filesystem::path(o.captures) / CaptureName(p, names[k])).string();
        if (!cv::imwrite(path, rig.Render(p, images[k], 1000 * p + k + 1)))
          return Unavailable(path + ": cannot write the capture");
        if (!stepped("patterns")) return cancelled;
      }
    }
    if (camera_path.empty()) {
      camera_path = (std::filesystem::path(o.captures) / "camera_rig.yaml").string();
      // A rig file holds at least two cameras: the filming camera first,
      // then the projectors' exact pinholes (the simulation's truth).
      Rig r;
      r.cameras.push_back(rig.camera());
      for (const CameraModel& p : rig.projectors()) r.cameras.push_back(p);
      CVBAR_RETURN_IF_ERROR(SaveRig(r, camera_path));
      camera_name = rig.camera().name;
    }
  }
  Result<Rig> rig = LoadRig(camera_path);
  if (!rig.ok()) return rig.status();
  const CameraModel* camera = nullptr;
  for (const CameraModel& c : rig->cameras)
    if (camera_name.empty() || c.name == camera_name) {
      camera = &c;
      break;
    }
  if (camera == nullptr)
    return InvalidArgument(camera_path + ": no camera named '" + camera_name + "'");
  CanvasRun run;
  run.camera = *camera;
  std::vector<DecodedProjector> decoded;
  std::vector<cv::Size> sizes;
  for (int p = 0; p < o.projectors; ++p) {
    say("decoding projector " + std::to_string(p));
    Result<std::vector<cv::Mat>> caps =
        LoadCaptures(o.captures, p, set, cv::Size(camera->width, camera->height));
    if (!caps.ok()) return caps.status();
    if (run.camera_image.empty())
      run.camera_image = (*caps)[0].clone();
    else
      run.camera_image = cv::max(run.camera_image, (*caps)[0]);
    decoded.push_back(DecodePatterns(*caps, set));
    sizes.push_back(o.projector_size);
    if (!stepped("decoding")) return cancelled;
  }
  const int decoded_steps = done;
  Result<CanvasCalibration> c = ComputeCanvasCalibration(
      *camera, decoded, sizes, o.canvas, progress, [&](int k, int, const char* stage) {
        done = decoded_steps + k;
        return !step || step(done, steps, stage);
      });
  if (!c.ok()) return c.status();
  run.calibration = std::move(*c);
  return run;
}

Result<CanvasCalibration> RunCanvasCalibration(
    const CanvasCommandOptions& o, const std::function<void(const std::string&)>& progress,
    const CanvasStepFn& step) {
  Result<CanvasRun> run = CalibrateCanvas(o, progress, step);
  if (!run.ok()) return run.status();
  if (!o.report.empty())
    CVBAR_RETURN_IF_ERROR(
        WriteCanvasReport(run->calibration, run->camera, run->camera_image, o.report));
  if (progress) progress("writing " + o.out);
  CVBAR_RETURN_IF_ERROR(WriteCanvasCalibration(run->calibration, o.out));
  return std::move(run->calibration);
}

}  // namespace cvbar
