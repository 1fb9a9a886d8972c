// CanvasDesk: the canvas calibration run in a worker thread, its progress
// and state as JSON, its images as PNG, and Accept's file.
#include "server/console/canvas_desk.h"

#include <stdlib.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <system_error>
#include <utility>
#include <vector>

#include "calib/opencv_error.h"
#include "server/base/json.h"

namespace cvbar {

// A finished run, drawn and encoded once (the getters only copy bytes).
struct CanvasDesk::Outcome {
  CanvasCalibration calibration;
  std::string usable_png;
  struct Projector {
    std::string displacement_png;
    double displacement_max_px = 0;
    double u0 = 0, v0 = 0, u1 = 0, v1 = 0;  // bounds of the valid cells' (u, v)
    int valid_cells = 0, cells = 0;
  };
  std::vector<Projector> projectors;
};

namespace {

Result<std::string> EncodePng(const cv::Mat& image, const std::string& what) {
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return Internal(what + ": cannot encode the PNG");
  } catch (const cv::Exception& e) {
    return Internal(what + ": cannot encode the PNG: " + OpenCvErrorLine(e));
  }
  return std::string(reinterpret_cast<const char*>(png.data()), png.size());
}

void WriteRect(JsonWriter& w, double x, double y, double width, double height, const char* format) {
  w.BeginObject();
  w.Key("x").Double(x, format).Key("y").Double(y, format);
  w.Key("width").Double(width, format).Key("height").Double(height, format);
  w.EndObject();
}

}  // namespace

CanvasDesk::CanvasDesk(CanvasDeskOptions options) : options_(std::move(options)) {}

CanvasDesk::~CanvasDesk() {
  Stop();
  if (!own_temp_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(own_temp_, ec);
  }
}

Status CanvasDesk::StartSimulated(CanvasCommandOptions run) {
  std::lock_guard control(control_mu_);
  std::string work = options_.work_folder;
  if (work.empty()) {
    if (own_temp_.empty()) {
      std::error_code ec;
      std::string tmpl = (std::filesystem::temp_directory_path(ec) / "cvbar-canvas-desk-XXXXXX");
      if (mkdtemp(tmpl.data()) == nullptr)
        return Unavailable(tmpl + ": cannot make the desk's work folder");
      own_temp_ = tmpl;
    }
    work = own_temp_;
  }
  run.simulate = true;
  run.captures = (std::filesystem::path(work) / "simulated").string();
  return Start(std::move(run), "simulated");
}

Status CanvasDesk::StartFromPatterns(const std::string& folder, const std::string& camera_rig,
                                     CanvasCommandOptions run) {
  std::lock_guard control(control_mu_);
  {
    std::lock_guard lock(mu_);
    if (state_ == "running") return FailedPrecondition("canvas: a calibration is running");
  }
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec))
    return InvalidArgument(folder + ": not a folder (of pattern captures)");
  run.simulate = false;
  run.captures = folder;
  run.camera = camera_rig;
  return Start(std::move(run), "patterns");
}

Status CanvasDesk::Start(CanvasCommandOptions run, const char* source) {
  {
    std::lock_guard lock(mu_);
    if (state_ == "running") return FailedPrecondition("canvas: a calibration is running");
  }
  if (options_.output_path.empty())
    return InvalidArgument("output_path: required (where Accept writes the canvas file)");
  run.out = options_.output_path;
  run.report.clear();
  run.patterns_out.clear();
  CVBAR_RETURN_IF_ERROR(run.Check());
  JoinWorker();  // a finished run's thread
  cancel_ = false;
  {
    std::lock_guard lock(mu_);
    state_ = "running";
    source_ = source;
    stage_ = run.simulate ? "patterns" : "decoding";
    error_.clear();
    step_ = steps_ = 0;
    projectors_ = run.projectors;
    started_ = finished_ = std::chrono::steady_clock::now();
    outcome_.reset();
  }
  try {
    worker_ = std::thread([this, run = std::move(run)] { Run(run); });
  } catch (const std::system_error& e) {
    std::lock_guard lock(mu_);
    state_ = "failed";
    error_ = std::string("canvas: cannot start the worker thread: ") + e.what();
    return Unavailable(error_);
  }
  return OkStatus();
}

void CanvasDesk::Run(CanvasCommandOptions run) {
  auto outcome = std::make_shared<Outcome>();
  // No exception leaves the worker: OpenCV's (and bad_alloc) become the
  // run's error line.
  Status status = [&]() -> Status {
    try {
      Result<CanvasRun> r =
          CalibrateCanvas(run, {}, [this](int step, int steps, const char* stage) {
            std::lock_guard lock(mu_);
            step_ = step;
            steps_ = steps;
            stage_ = stage;
            return !cancel_.load();
          });
      if (!r.ok()) return r.status();
      Result<std::string> usable =
          EncodePng(DrawCanvasUsable(r->calibration, r->camera, r->camera_image), "usable area");
      if (!usable.ok()) return usable.status();
      outcome->usable_png = std::move(*usable);
      for (const ProjectorCalibration& p : r->calibration.projectors) {
        Outcome::Projector o;
        Result<std::string> png =
            EncodePng(DrawCanvasDisplacement(p, &o.displacement_max_px), p.name + " displacement");
        if (!png.ok()) return png.status();
        o.displacement_png = std::move(*png);
        o.u0 = o.v0 = std::numeric_limits<double>::infinity();
        o.u1 = o.v1 = -std::numeric_limits<double>::infinity();
        o.cells = static_cast<int>(p.canvas_valid.total());
        for (int row = 0; row < p.canvas_valid.rows; ++row)
          for (int col = 0; col < p.canvas_valid.cols; ++col) {
            const cv::Vec2f uv = p.canvas_to_projector.at<cv::Vec2f>(row, col);
            if (!p.canvas_valid.at<uchar>(row, col) || std::isnan(uv[0])) continue;
            ++o.valid_cells;
            o.u0 = std::min<double>(o.u0, uv[0]), o.u1 = std::max<double>(o.u1, uv[0]);
            o.v0 = std::min<double>(o.v0, uv[1]), o.v1 = std::max<double>(o.v1, uv[1]);
          }
        if (o.valid_cells == 0) o.u0 = o.v0 = o.u1 = o.v1 = 0;
        outcome->projectors.push_back(std::move(o));
      }
      outcome->calibration = std::move(r->calibration);
      return OkStatus();
    } catch (const cv::Exception& e) {
      return Internal("canvas: " + OpenCvErrorLine(e));
    } catch (const std::exception& e) {
      return Internal(std::string("canvas: ") + e.what());
    }
  }();
  std::lock_guard lock(mu_);
  finished_ = std::chrono::steady_clock::now();
  if (status.ok()) {
    state_ = "done";
    outcome_ = std::move(outcome);
  } else {
    state_ = "failed";
    error_ = status.message();
  }
}

void CanvasDesk::JoinWorker() {
  if (worker_.joinable()) worker_.join();
}

std::string CanvasDesk::StateJson() const {
  std::lock_guard lock(mu_);
  const auto end = state_ == "running" ? std::chrono::steady_clock::now() : finished_;
  JsonWriter w;
  w.BeginObject();
  w.Key("state").String(state_).Key("source").String(source_);
  w.Key("step").Int(step_).Key("steps").Int(steps_).Key("stage").String(stage_);
  w.Key("projectors").Int(projectors_);
  w.Key("seconds").Double(std::chrono::duration<double>(end - started_).count(), "%.3f");
  w.Key("error").String(error_).Key("written").String(written_);
  if (outcome_ != nullptr) {
    const CanvasCalibration& c = outcome_->calibration;
    w.Key("usable");
    WriteRect(w, c.x0, c.y0, c.width_m(), c.height_m(), "%.4f");
    w.Key("pixels_per_metre").Number(c.pixels_per_metre);
    w.Key("projector_areas").BeginArray();
    for (size_t i = 0; i < c.projectors.size(); ++i) {
      const ProjectorCalibration& p = c.projectors[i];
      const Outcome::Projector& o = outcome_->projectors[i];
      w.BeginObject();
      w.Key("name").String(p.name).Key("width").Int(p.width).Key("height").Int(p.height);
      w.Key("usable");
      WriteRect(w, o.u0, o.v0, o.u1 - o.u0, o.v1 - o.v0, "%.2f");
      w.Key("valid_cells").Int(o.valid_cells).Key("cells").Int(o.cells);
      w.Key("displacement_max_px").Double(o.displacement_max_px, "%.3f");
      w.EndObject();
    }
    w.EndArray();
  }
  w.EndObject();
  return w.str();
}

Result<std::string> CanvasDesk::UsablePng() const {
  std::lock_guard lock(mu_);
  if (outcome_ == nullptr)
    return FailedPrecondition("canvas: no calibration to show (state " + state_ + ")");
  return outcome_->usable_png;
}

Result<std::string> CanvasDesk::DisplacementPng(int projector) const {
  std::lock_guard lock(mu_);
  if (outcome_ == nullptr)
    return FailedPrecondition("canvas: no calibration to show (state " + state_ + ")");
  const int count = static_cast<int>(outcome_->projectors.size());
  if (projector < 0 || projector >= count)
    return InvalidArgument("projector: " + std::to_string(projector) + " is not in [0, " +
                           std::to_string(count) + ")");
  return outcome_->projectors[projector].displacement_png;
}

Status CanvasDesk::Accept() {
  std::shared_ptr<const Outcome> outcome;
  {
    std::lock_guard lock(mu_);
    if (outcome_ == nullptr)
      return FailedPrecondition("canvas: no calibration to accept (state " + state_ + ")");
    outcome = outcome_;
  }
  CVBAR_RETURN_IF_ERROR(WriteCanvasCalibration(outcome->calibration, options_.output_path));
  std::lock_guard lock(mu_);
  written_ = options_.output_path;
  return OkStatus();
}

void CanvasDesk::Discard() {
  std::lock_guard control(control_mu_);
  cancel_ = true;
  JoinWorker();
  cancel_ = false;
  std::lock_guard lock(mu_);
  state_ = "idle";
  source_.clear();
  stage_.clear();
  error_.clear();
  step_ = steps_ = projectors_ = 0;
  started_ = finished_ = std::chrono::steady_clock::now();
  outcome_.reset();
}

void CanvasDesk::Stop() {
  std::lock_guard control(control_mu_);
  cancel_ = true;
  JoinWorker();
  cancel_ = false;
}

}  // namespace cvbar
