#include "calib/calib_cli.h"

#include <Eigen/Core>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "calib/camera_calibration.h"
#include "calib/canvas_calibration.h"
#include "calib/extrinsics.h"
#include "calib/rig_calibration.h"
#include "calib/stereo_calibration.h"
#include "calib/synthetic_export.h"
#include "server/base/cli.h"
#include "server/base/log.h"
#include "server/vision/camera.h"

namespace cvbar {
namespace {

int Fail(const Status& s) {
  std::fprintf(stderr, "cvbar-calib: %s\n", s.message().c_str());
  return 1;
}

int RunSynthetic(const SyntheticExportOptions& o) {
  if (Status s = ExportSyntheticSequence(o); !s.ok()) return Fail(s);
  std::printf("cvbar-calib: wrote %d frames to %s\n", o.frames, o.out_dir.c_str());
  return 0;
}

int RunCheckRig(const std::string& path) {
  Result<Rig> rig = LoadRig(path);
  if (!rig.ok()) return Fail(rig.status());
  for (const auto& c : rig->cameras) {
    const Eigen::Vector3d p = c.CentreInWorld();
    std::printf("%s: %dx%d f=%.1f px, centre (%.4f, %.4f, %.4f) m\n", c.name.c_str(), c.width,
                c.height, c.K(0, 0), p.x(), p.y(), p.z());
  }
  if (rig->cameras.size() >= 2) {
    std::printf("baseline %s-%s: %.4f m\n", rig->cameras[0].name.c_str(),
                rig->cameras[1].name.c_str(),
                (rig->cameras[0].CentreInWorld() - rig->cameras[1].CentreInWorld()).norm());
  }
  return 0;
}

// --board, --square, --detector, --marker, --dictionary, for both commands.
void AddBoardOptions(cli::OptionList& cmd, BoardSpec* board) {
  cmd.Value("board", "COLSxROWS",
            "chessboard inner corners (default 9x6), or charuco:COLSxROWS squares",
            [board](const std::string& t) { return ParseBoardSize(t, board); })
      .Value("square", &board->square_m, "METRES", "square size (default 0.025)")
      .Value("detector", "sb|classic", "chessboard detector (default sb)",
             [board](const std::string& t) { return ParseDetector(t, &board->detector); })
      .Value("marker", &board->marker_m, "METRES", "ChArUco marker size (< --square)")
      .Value("dictionary", &board->dictionary, "NAME",
             "ChArUco markers: 4X4_50 (default), 5X5_100, 6X6_250, ...");
}

int RunCamera(const CameraCalibrationOptions& o) {
  Result<CameraCalibration> c = RunCameraCalibration(o);
  if (!c.ok()) return Fail(c.status());
  for (const RejectedView& r : c->rejected)
    std::printf("rejected %s: %s\n", r.name.c_str(), r.reason.c_str());
  const cv::Mat& K = c->camera_matrix;
  std::printf("%zu views, %dx%d: fx %.3f fy %.3f cx %.3f cy %.3f px\ndistortion", c->views.size(),
              c->image_size.width, c->image_size.height, K.at<double>(0, 0), K.at<double>(1, 1),
              K.at<double>(0, 2), K.at<double>(1, 2));
  for (int k = 0; k < c->distortion_coefficients.cols; ++k)
    std::printf(" %.6f", c->distortion_coefficients.at<double>(0, k));
  std::printf("\nrms %.4f px\nwrote %s\n", c->rms, o.out.c_str());
  return 0;
}

int RunStereo(const StereoCalibrationOptions& o) {
  Result<StereoCalibration> c = RunStereoCalibration(o);
  if (!c.ok()) return Fail(c.status());
  for (const RejectedView& r : c->rejected)
    std::printf("rejected %s: %s\n", r.name.c_str(), r.reason.c_str());
  for (int k = 0; k < 2; ++k) {
    const cv::Mat& K = k == 0 ? c->K1 : c->K2;
    std::printf("camera %d: fx %.3f fy %.3f cx %.3f cy %.3f px\n", k + 1, K.at<double>(0, 0),
                K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2));
  }
  const double baseline = cv::norm(c->T);
  std::printf("%zu pairs, %dx%d: baseline %.5f m, T (%.5f, %.5f, %.5f) m\n", c->left_views.size(),
              c->image_size.width, c->image_size.height, baseline, c->T.at<double>(0),
              c->T.at<double>(1), c->T.at<double>(2));
  std::printf("rms %.4f px (intrinsics fixed %.4f px", c->rms, c->rms_fixed);
  if (c->rms_joint >= 0) std::printf(", joint refinement %.4f px", c->rms_joint);
  std::printf(")%s\nwrote %s\n", c->refined ? ", refined" : "", o.out.c_str());
  if (!o.rig_out.empty()) std::printf("wrote %s (world = camera 1)\n", o.rig_out.c_str());
  return 0;
}

int RunRig(const RigCalibrationOptions& o) {
  Result<RigCalibration> c = RunRigCalibration(o);
  if (!c.ok()) return Fail(c.status());
  const BaResult& ba = c->ba;
  for (const std::string& r : c->rejected) std::printf("rejected %s\n", r.c_str());
  for (const BaCamera& cam : ba.cameras) {
    const Eigen::Vector3d centre = cam.camera_from_rig.Inverse().translation;
    std::printf("%s: fx %.3f fy %.3f cx %.3f cy %.3f px, centre (%.5f, %.5f, %.5f) m\n",
                cam.name.c_str(), cam.intrinsics(0), cam.intrinsics(1), cam.intrinsics(2),
                cam.intrinsics(3), centre.x(), centre.y(), centre.z());
  }
  std::printf(
      "bundle adjustment: rms %.4f px (start %.4f px), %d corners, %d outliers, %d rounds, "
      "%d iterations\n",
      ba.rms_after_px, ba.rms_before_px, ba.corners_used, ba.corners_rejected, ba.rounds,
      ba.iterations);
  std::printf("board warp: x %.3f mm, y %.3f mm\n", ba.warp.x * 1e3, ba.warp.y * 1e3);
  if (c->opencv_rms_px >= 0)
    std::printf("same corners: bundle adjustment %.4f px, cv::stereoCalibrate %.4f px\n",
                c->ba_rms_on_opencv_views_px, c->opencv_rms_px);
  for (size_t k = 0; k < c->working_points.size(); ++k)
    std::printf("triangulation 1-sigma at %.1f m: %.3f mm (worst axis %.3f mm)\n",
                kWorkingDistancesM[k], c->working_points[k].RadiusMm(),
                c->working_points[k].WorstAxisMm());
  std::printf(
      "time: intrinsics %.2f s, bundle adjustment %.2f s, total %.2f s\nwrote %s (world = %s)\n",
      c->seconds[0], c->seconds[1], c->seconds[2], o.out.c_str(), ba.cameras[0].name.c_str());
  return 0;
}

// "WxH", both in [1, 16384].
Status ParseSize(const std::string& text, cv::Size* out) {
  int w = 0, h = 0;
  char x = 0, rest = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &rest) != 3 || x != 'x' || w < 1 || h < 1 ||
      w > 16384 || h > 16384)
    return InvalidArgument("'" + text + "' is not WIDTHxHEIGHT");
  *out = cv::Size(w, h);
  return OkStatus();
}

int RunCanvas(const CanvasCommandOptions& o) {
  Result<CanvasCalibration> c = RunCanvasCalibration(o, [](const std::string& line) {
    std::printf("canvas: %s\n", line.c_str());
    std::fflush(stdout);
  });
  if (!c.ok()) return Fail(c.status());
  std::printf("usable area %.4f x %.4f m at (%.4f, %.4f)..(%.4f, %.4f) m, %.0f px/m\n",
              c->width_m(), c->height_m(), c->x0, c->y0, c->x1, c->y1, c->pixels_per_metre);
  for (const ProjectorCalibration& p : c->projectors)
    std::printf("%s: %dx%d, %d of %d canvas cells valid\n", p.name.c_str(), p.width, p.height,
                cv::countNonZero(p.canvas_valid), p.canvas_valid.rows * p.canvas_valid.cols);
  std::printf("wrote %s\n", o.out.c_str());
  return 0;
}

int RunExtrinsicsCommand(const ExtrinsicsOptions& o) {
  Result<ExtrinsicsResult> r = RunExtrinsics(o);
  if (!r.ok()) return Fail(r.status());
  std::printf("%s mode written; board %s at (%.4f, %.4f, %.4f) m in the canvas frame\n",
              o.independent ? "independent" : "joint", o.board.Text().c_str(),
              o.Placement().centre_in_canvas.x(), o.Placement().centre_in_canvas.y(),
              o.Placement().centre_in_canvas.z());
  for (const ExtrinsicsCamera& c : r->cameras) {
    std::printf("camera %s: centre (%.5f, %.5f, %.5f) m", c.name.c_str(), c.centre_in_canvas.x(),
                c.centre_in_canvas.y(), c.centre_in_canvas.z());
    if (c.rms_px < 0) {
      std::printf(", no image (carried by the rig)\n");
      continue;
    }
    std::printf(", rms %.4f px (independent %.4f px), joint vs independent %.3f mm %.4f deg\n",
                c.rms_px, c.independent_rms_px, c.disagreement_m * 1e3, c.disagreement_deg);
  }
  std::printf("rms %.4f px\nwrote %s\n", r->rms_px, o.out.c_str());
  return 0;
}

// "a,b,c" -> {a, b, c} for a list option (SplitNames, the flag named by
// the command-line layer).
Status ParseList(const std::string& text, std::vector<std::string>* out) {
  Result<std::vector<std::string>> items = SplitNames("", text);
  if (!items.ok()) return items.status();
  *out = *std::move(items);
  return OkStatus();
}

Status ParseXY(const std::string& text, std::optional<Eigen::Vector2d>* out) {
  const size_t comma = text.find(',');
  double x = 0, y = 0;
  if (comma == std::string::npos || !cli::ParseValue(text.substr(0, comma), &x).ok() ||
      !cli::ParseValue(text.substr(comma + 1), &y).ok())
    return InvalidArgument("'" + text + "' is not X,Y");
  *out = Eigen::Vector2d(x, y);
  return OkStatus();
}

}  // namespace

int CalibMain(int argc, const char* const* argv) {
  InitLogFromEnv();
  SyntheticExportOptions synthetic;
  std::string rig_path;
  cli::CommandLine cl("cvbar-calib", "Offline calibration tools.");
  cl.options().Value("log-level", "SPEC", "error|warn|info|debug, or e.g. info,calib=debug",
                     cli::ParseLogLevel);
  cl.AddCommand("synthetic",
                "export the synthetic rig as image sequences + rig.yaml +\n"
                "tracking.yaml + truth.jsonl")
      .Value("out", &synthetic.out_dir, "DIR", "output directory")
      .Required()
      .Value("scenario", &synthetic.scenario, "NAME", "synthetic scenario (default default)")
      .Value("frames", &synthetic.frames, "N", "frames to export (default 60)")
      .Value("fps", &synthetic.fps, "F", "frame rate (default 30)");
  CameraCalibrationOptions camera;
  cli::OptionList& camera_cmd =
      cl.AddCommand("camera", "calibrate one camera (Zhang) from board views")
          .Value("images", &camera.images, "GLOB", "board images, e.g. 'views/*.png' (sorted)")
          .Value("video", &camera.video, "FILE", "board views from a video file")
          .Value("every", &camera.every, "N", "--video: every Nth frame (default 1)")
          .Value("device", &camera.device, "DEV", "board views from a live V4L2 camera")
          .Value("views", &camera.views, "N", "--device: views to keep (default 20)")
          .Value("recording", &camera.recording, "FILE", "a cvbar-trackd --record recording")
          .Value("camera", &camera.camera, "NAME", "--recording: its camera to calibrate");
  AddBoardOptions(camera_cmd, &camera.board);
  camera_cmd
      .Value("model", "5|rational8", "distortion model (default 5)",
             [&camera](const std::string& t) { return ParseDistortionModel(t, &camera.model); })
      .Value("max-view-error", &camera.max_view_error_px, "PX",
             "views above max(PX, 3 x median view RMS) are rejected (default 1)")
      .Value("out", &camera.out, "FILE", "camera.yml (OpenCV FileStorage)")
      .Required()
      .Value("report", &camera.report, "FILE", "PNG report: corner coverage, per-view errors");
  StereoCalibrationOptions stereo;
  bool no_refine = false;
  cli::OptionList& stereo_cmd =
      cl.AddCommand("stereo", "calibrate a camera pair from board image pairs or a recording")
          .Value("left", &stereo.left, "GLOB", "camera 1 images, e.g. 'left/*.png' (sorted)")
          .Value("right", &stereo.right, "GLOB",
                 "camera 2 images, paired with --left in sorted order")
          .Value("recording", &stereo.recording, "FILE",
                 "pairs from a cvbar-trackd --record recording")
          .Value("cameras", &stereo.cameras, "A,B", "--recording: its two cameras");
  AddBoardOptions(stereo_cmd, &stereo.board);
  stereo_cmd
      .Value("model", "5|rational8", "distortion model (default 5)",
             [&stereo](const std::string& t) { return ParseDistortionModel(t, &stereo.model); })
      .Value("max-view-error", &stereo.max_view_error_px, "PX",
             "pairs above max(PX, 3 x median pair RMS) are rejected (default 1)")
      .Flag("no-refine", &no_refine, "keep the intrinsics fixed (no joint refinement)")
      .Value("out", &stereo.out, "FILE", "stereo.yml (OpenCV FileStorage: K1 D1 K2 D2 R T E F)")
      .Required()
      .Value("rig-out", &stereo.rig_out, "FILE",
             "also a cvbar rig file for cvbar-trackd (world = camera 1)")
      .Value("report", &stereo.report, "FILE", "PNG report: both cameras' coverage, pair errors");
  RigCalibrationOptions rig;
  bool no_warp = false;
  cli::OptionList& rig_cmd =
      cl.AddCommand("rig", "calibrate N >= 2 cameras together (Ceres bundle adjustment)")
          .Value("images", &rig.images, "DIR",
                 "one subfolder per camera (its name); images matched by file name")
          .Value("recording", &rig.recording, "FILE",
                 "or the sets of a cvbar-trackd --record recording")
          .Value("cameras", "A,B,...", "--recording: its cameras (default all)",
                 [&rig](const std::string& t) { return ParseList(t, &rig.cameras); });
  AddBoardOptions(rig_cmd, &rig.board);
  rig_cmd.Value("loss-scale", &rig.ba.loss_scale_px, "PX", "robust (Cauchy) loss scale (default 1)")
      .Value("outlier-sigmas", &rig.ba.outlier_sigmas, "K",
             "corners beyond K robust sigmas are outliers (default 4)")
      .Flag("no-warp", &no_warp, "treat the board as flat (no warp estimate)")
      .Value("out", &rig.out, "FILE", "rig.yaml for cvbar-trackd (world = the first camera)")
      .Required()
      .Value("report", &rig.report, "FILE",
             "PNG report: residual vectors, projection uncertainty, figures");
  CanvasCommandOptions canvas;
  bool patterns_only = false;
  cl.AddCommand("canvas",
                "projector-canvas calibration: usable area and per-projector\n"
                "canvas<->projector maps from Gray-code + phase-shift captures")
      .Value("captures", &canvas.captures, "DIR",
             "captures p<I>_<pattern>.png (with --simulate: written there)")
      .Flag("simulate", &canvas.simulate, "render the captures with the built-in simulated rig")
      .Value("patterns-out", &canvas.patterns_out, "DIR", "write the pattern images to project")
      .Flag("patterns-only", &patterns_only, "only write --patterns-out, calibrate nothing")
      .Value("camera", &canvas.camera, "FILE",
             "rig file with the camera, world = canvas frame (simulate: its own)")
      .Value("camera-name", &canvas.camera_name, "NAME", "camera in --camera (default the first)")
      .Value("projectors", &canvas.projectors, "N", "projector count (default 2)")
      .Value("projector-size", "WxH", "projector resolution (default 1024x768)",
             [&canvas](const std::string& t) { return ParseSize(t, &canvas.projector_size); })
      .Value("sim-camera-size", "WxH", "simulated camera resolution (default 1280x960)",
             [&canvas](const std::string& t) { return ParseSize(t, &canvas.sim_camera_size); })
      .Value("pixels-per-metre", &canvas.canvas.pixels_per_metre, "PPM",
             "canvas grid resolution (default 0: the projectors' own)")
      .Value("out", &canvas.out, "FILE", "canvas.yml (OpenCV FileStorage)")
      .Value("report", &canvas.report, "FILE", "PNG report: usable area, displacement fields");
  ExtrinsicsOptions extr;
  cl.AddCommand("extrinsics",
                "place a calibrated rig in the canvas frame from one board image per camera")
      .Value("rig", &extr.rig, "FILE", "rig.yaml (intrinsics and relative poses), or")
      .Value("stereo", &extr.stereo, "FILE",
             "stereo.yml from cvbar-calib stereo (cameras left, right)")
      .Value("images", "LIST", "NAME=FILE,... per camera, or FILE,... in the rig's camera order",
             [&extr](const std::string& t) { return ParseList(t, &extr.images); })
      .Required()
      .Value("board", "COLSxROWS", "inner corners of the chessboard (default 9x6)",
             [&extr](const std::string& t) { return ParseBoardSize(t, &extr.board); })
      .Value("square", &extr.board.square_m, "METRES", "square size (default 0.025)")
      .Value("detector", "sb|classic", "chessboard detector (default sb)",
             [&extr](const std::string& t) { return ParseDetector(t, &extr.board.detector); })
      .Value("board-on-canvas", "X,Y",
             "board flat on the canvas, centre at (X, Y, 0) m, facing the viewer, or",
             [&extr](const std::string& t) { return ParseXY(t, &extr.board_on_canvas); })
      .Value("board-at", &extr.board_at, "X,Y,Z",
             "board parallel to the canvas at z = Z, centre (X, Y, Z) m, facing the canvas")
      .Value("board-rotation", &extr.board_rotation_deg, "DEG",
             "in-plane turn about canvas +z (default 0)")
      .Flag("independent", &extr.independent,
            "write each camera's own solvePnP pose (default: the rig moved rigidly)")
      .Value("out", &extr.out, "FILE", "rig.yaml in the canvas frame")
      .Required();
  cl.AddCommand("check-rig", "validate a rig calibration file and print its cameras")
      .Arg("FILE", &rig_path);
  std::string command;
  if (std::optional<int> exit = cl.ParseOrExit(argc, argv, &command)) return *exit;
  if (command == "synthetic") {
    if (Status s = synthetic.Check(); !s.ok()) return cl.UsageError(s);
    return RunSynthetic(synthetic);
  }
  if (command == "camera") {
    if (Status s = camera.Check(); !s.ok()) return cl.UsageError(s);
    if (Status s = camera.CheckInput(); !s.ok()) return cl.UsageError(s);
    return RunCamera(camera);
  }
  if (command == "stereo") {
    stereo.refine = !no_refine;
    if (Status s = stereo.Check(); !s.ok()) return cl.UsageError(s);
    if (Status s = stereo.CheckInput(); !s.ok()) return cl.UsageError(s);
    return RunStereo(stereo);
  }
  if (command == "rig") {
    rig.ba.estimate_warp = !no_warp;
    if (Status s = rig.Check(); !s.ok()) return cl.UsageError(s);
    return RunRig(rig);
  }
  if (command == "canvas") {
    if (patterns_only) {
      PatternSet set;
      set.width = canvas.projector_size.width;
      set.height = canvas.projector_size.height;
      if (canvas.patterns_out.empty())
        return cl.UsageError(InvalidArgument("--patterns-only: needs --patterns-out"));
      if (Status s = set.Check(); !s.ok()) return cl.UsageError(s);
      if (Status s = WritePatterns(set, canvas.patterns_out); !s.ok()) return Fail(s);
      std::printf("wrote %zu patterns to %s\n", set.Names().size(), canvas.patterns_out.c_str());
      return 0;
    }
    if (Status s = canvas.Check(); !s.ok()) return cl.UsageError(s);
    return RunCanvas(canvas);
  }
  if (command == "extrinsics") {
    if (Status s = extr.Check(); !s.ok()) return cl.UsageError(s);
    return RunExtrinsicsCommand(extr);
  }
  return RunCheckRig(rig_path);
}

}  // namespace cvbar
