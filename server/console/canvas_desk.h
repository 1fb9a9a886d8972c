// CanvasDesk: the console's canvas calibration desk. It runs the projector
// canvas calibration of `cvbar-calib canvas` (calib/canvas_calibration.h)
// in a worker thread of its own, with progress, keeps the result in memory
// for the operator to look at (the usable area, each projector's
// displacement field), and writes the canvas file (cvbar.canvas.v1,
// calib/canvas_file.h) only when accepted.
//
// A run is either simulated (the built-in two-projector canvas rig,
// server/sim/canvas_rig.h, as `cvbar-calib canvas --simulate`: its captures
// go to a work folder) or taken from a folder of captured camera images of
// each projected pattern (p<I>_<pattern>.png, calib/canvas_patterns.h, as
// `cvbar-calib canvas --captures DIR --camera rig.yaml`).
//
// States: idle -> running -> done | failed; Start again from done or
// failed (the previous result is dropped), Discard back to idle. Every
// method may be called from any thread; none blocks on the run except
// Stop and Discard (which cancel it at its next step and join the worker).
//
//   CanvasDesk desk({.output_path = "canvas.yml"});
//   CVBAR_RETURN_IF_ERROR(desk.StartSimulated());
//   ... poll desk.StateJson() until "state" is "done" ...
//   Result<std::string> png = desk.UsablePng();
//   CVBAR_RETURN_IF_ERROR(desk.Accept());  // writes canvas.yml
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "calib/canvas_calibration.h"
#include "server/base/status.h"

namespace cvbar {

struct CanvasDeskOptions {
  std::string output_path;  // where Accept writes the canvas file; required by the Starts
  // Simulated captures go to work_folder/simulated; empty: a fresh folder
  // under the system's temporary folder, removed with the desk.
  std::string work_folder;
};

class CanvasDesk {
 public:
  explicit CanvasDesk(CanvasDeskOptions options);
  ~CanvasDesk();  // Stop()s, removes its own temporary folder
  CanvasDesk(const CanvasDesk&) = delete;
  CanvasDesk& operator=(const CanvasDesk&) = delete;

  // Starts a simulated run. `run` is cvbar-calib canvas's options (its
  // defaults: 2 projectors of 1024x768, a 1280x960 camera, the grid at the
  // projectors' resolution); the desk sets simulate, captures (the work
  // folder), out (output_path), and clears report and patterns_out; `camera`
  // empty means the simulated rig's own. FAILED_PRECONDITION while running;
  // INVALID_ARGUMENT naming the option that fails CanvasCommandOptions::Check
  // (or output_path when empty); UNAVAILABLE when the work folder cannot be
  // made.
  Status StartSimulated(CanvasCommandOptions run = {});
  // Starts a run on the captures in `folder` (p<I>_<pattern>.png) filmed by
  // the camera of rig file `camera_rig` (world = canvas frame; run.camera_name
  // picks it, default the first). As above; INVALID_ARGUMENT
  // "<folder>: not a folder" when it is not one. A missing or wrong-sized
  // capture fails the run (state "failed") with a line naming the file.
  Status StartFromPatterns(const std::string& folder, const std::string& camera_rig,
                           CanvasCommandOptions run = {});

  // {"state":"idle|running|done|failed","source":"simulated|patterns|",
  //  "step":K,"steps":N (0 until the first step ends; CanvasStepFn),
  //  "stage":"patterns|decoding|fitting|maps" (the last finished step's;
  //  before one, the first stage),"projectors":P,
  //  "seconds":run time so far,"error":"" or one line,"written":"" or the
  //  path Accept wrote, and when done:
  //  "usable":{"x","y","width","height"} the usable rectangle in the canvas
  //    frame, metres, (x, y) its lower-left corner; "pixels_per_metre";
  //  "projector_areas":[{"name","width","height" (its frame, px),
  //    "usable":{"x","y","width","height"} projector px bounding the usable
  //    rectangle's valid cells,"valid_cells","cells","displacement_max_px"}]}
  std::string StateJson() const;
  // The usable area's outline over the camera's image of all projectors'
  // white (DrawCanvasUsable), camera-sized. FAILED_PRECONDITION unless done.
  Result<std::string> UsablePng() const;
  // Projector `projector`'s displacement field, its canvas -> projector map
  // minus the best-fit homography (DrawCanvasDisplacement; hue: direction,
  // brightness: length up to displacement_max_px), grid-sized.
  // FAILED_PRECONDITION unless done; INVALID_ARGUMENT for an unknown projector.
  Result<std::string> DisplacementPng(int projector) const;

  // Writes the result to output_path atomically (WriteCanvasCalibration:
  // a temporary read back with LoadCanvasCalibration, then renamed). It
  // blocks while it writes (2 x 1024x768 projectors: ~40 MB, over a second),
  // so call it off the server's io thread.
  // FAILED_PRECONDITION unless done; the writer's status otherwise.
  Status Accept();
  // Cancels a run (as Stop) and drops the result: idle.
  void Discard();
  // Cancels a running calibration at its next step (state failed,
  // "canvas: cancelled") and joins the worker; no-op when none runs.
  void Stop();

 private:
  struct Outcome;  // a finished run: calibration, images (canvas_desk.cc)
  Status Start(CanvasCommandOptions run, const char* source);
  void Run(CanvasCommandOptions run);
  void JoinWorker();  // control_mu_ held

  const CanvasDeskOptions options_;
  std::string own_temp_;   // a temporary work folder this desk made
  std::mutex control_mu_;  // Start, Stop, Discard: one at a time
  std::thread worker_;     // control_mu_
  std::atomic<bool> cancel_{false};

  mutable std::mutex mu_;  // everything below
  std::string state_ = "idle", source_, stage_, error_, written_;
  int step_ = 0, steps_ = 0, projectors_ = 0;
  std::chrono::steady_clock::time_point started_, finished_;
  std::shared_ptr<const Outcome> outcome_;
};

}  // namespace cvbar
