// cvbar-render's composition root (part of cvbar_render_app, beside
// render_app.h): from the parsed options, the run's parts -- the pose
// input, the sink, the volume or brick store, the renderer with its stages
// (warp for projectors, overlay) -- and the frame loop's options and the
// run report's description (frame_loop.h, run_report.h). It renders
// nothing; RunRenderApp() runs the loop over them and chooses the exit code.
//
//   CVBAR_ASSIGN_OR_RETURN(RenderRun run, ComposeRenderRun(options));
//   run.loop.stop = &stop_flag;
//   Result<FrameLoopEnd> end = RunFrameLoop(run.loop, run.parts, &run.report);
#pragma once

#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/render/display_sink.h"
#include "client/render/frame_loop.h"
#include "client/render/output_sink.h"
#include "client/render/pose_input.h"
#include "client/render/render_app.h"
#include "client/render/run_report.h"
#include "client/render/volume_renderer.h"
#include "server/base/cli.h"
#include "server/base/status.h"

namespace cvbar {

// --timing FILE.csv (render_app_displays.cc): one row per shown frame, in
// ns on CLOCK_MONOTONIC (frame_timing.h), under the header
//   index,capture_ns,sampled_ns,render_start_ns,render_end_ns,warp_end_ns,shown_ns,target_ns
// streamed into FILE.tmp and renamed to FILE by Finish(), so FILE is always
// a whole run's file (a run that fails leaves none).
class TimingCsv {
 public:
  // kUnavailable "FILE: cannot write the frame times (why)".
  static Result<std::unique_ptr<TimingCsv>> Open(const std::string& path);
  ~TimingCsv();  // unfinished: the temporary file is removed
  TimingCsv(const TimingCsv&) = delete;
  TimingCsv& operator=(const TimingCsv&) = delete;
  void Add(const FrameTimes& t);
  // Closes and renames; kUnavailable naming the file when a write failed.
  Status Finish();
  int rows() const { return rows_; }

 private:
  TimingCsv(std::string path, std::FILE* f) : path_(std::move(path)), f_(f) {}
  std::string path_;
  std::FILE* f_;
  int rows_ = 0;
};

struct RenderRun {
  std::unique_ptr<PoseInput> poses;
  // Before the sink: destroyed after it (a display sink's surfaces and
  // swapchains belong to the renderer's instance and device).
  std::unique_ptr<VolumeRenderer> renderer;  // owns the volume source and the stages
  std::unique_ptr<OutputSink> sink;
  std::unique_ptr<FrameLock> lock;    // --frame-lock
  FrameLoopParts parts;               // points into the parts above
  FrameLoopOptions loop;              // stop unset: the caller's flag
  RunReport report;                   // the run's description; the loop adds the rest
  std::unique_ptr<TimingCsv> timing;  // --timing, fed by loop.on_frame_times
};

// Builds the parts in the order that reports cheap failures first: the
// screens (--canvas/--config), the pose input (a missing daemon), the sink
// (an unwritable --out), then the volume, its look (printed: "render: look
// ..."), the renderer and its stages. Errors: the first part's that fails.
Result<RenderRun> ComposeRenderRun(const RenderAppOptions& options);

// --sink display (render_app_displays.cc): one window per output -- the two
// eyes side by side at --width x --height from --window-at, or each
// projector output at its config offset (plus --window-at) and its map's
// size -- with --screen or the config's `screen` and `present` per output.
Result<std::unique_ptr<DisplaySink>> OpenDisplaySinkFor(const RenderAppOptions& options,
                                                        const std::vector<ScreenOutput>& outputs,
                                                        const std::vector<WarpMap>& maps);
// The late correction's plane for a choice (render_app.h) and the volume's
// box: metres in front of the canvas; unset: no correction.
std::optional<double> LateCorrectionDepth(const LateCorrectionChoice& choice,
                                          const VolumeInfo& info, const VolumePlacement& placement,
                                          const CanvasGeometry& canvas, DvrMode mode);

// --connect's HOST:PORT ("--connect: 'x' is not HOST:PORT"); render_app.cc.
Result<cli::HostPort> ParseConnect(const std::string& text);

}  // namespace cvbar
