// cvbar-render's application: options, parsing, and the one entry point.
//
// RunRenderApp() loads the volume, creates the renderer, and renders
// `frames` stereo frames into a sink (PNG files, raw RGBA records, or
// nothing), taking the head position from a fixed --head, the orbit path,
// a pose dump (--poses) or the newest PoseFrame of cvbar-trackd's pose
// stream (the object named by --object). The look (--preset, --tf,
// --window; ChooseLook) is printed before rendering:
//   render: look mri-brain (MRI, histogram: ...), window 62.2..119.8 data units
// A brick store (--volume X.cvbs, by extension or magic) renders through
// PagedVolumeSource with --ram-budget, --gpu-budget, --upload-budget (MiB);
// its look comes from its finest level of at most 64 M voxels (ReadLookLevel),
// and the end adds a line
//   render: bricks: requested 120, resident RAM 300 / GPU 250 bricks ..., complete since frame 12
// A still picture waits for the full view: with a brick store, a sink that
// keeps its frames (png, raw to a regular file; OutputSink::keeps_frames)
// and a fixed --head, each frame is rendered until the store reports the
// view complete (PagedVolumeStats::complete_since) and only that rendering
// is written; after --complete-timeout S (default 30) the last one is
// written and stderr says so. Live sinks (null, shm, raw to a pipe) and a
// moving head (--connect, --poses, --head-path) never wait:
//   render: still frames: 1 written after 9 renderings (complete), 0.61 s waiting
// At the end it prints
//   render: 10 stereo frames, 8.13 stereo frames/s, coverage 31.0%, volume 110.2 ms[, warp
//   0.42 ms], readback 4.1 ms per stereo frame (800x600 per eye, device llvmpipe ...)
//
// Projectors: `--canvas canvas.yml` (a `cvbar-calib canvas` file) or
// `--config render.yaml` (screens and projectors, client/render/screen_config.h)
// render the canvas file's usable rectangle per eye at --width x --height
// and warp each output into its projector's pixels (WarpStage); the exit
// line then gives the warp pass's GPU time per frame (timestamp queries;
// the mean over frames 2..N when N > 1, the first pays shader compilation). Without either, the
// two eye images of the canvas are written as before.
//
// DICOM: --volume DIR|DICOMDIR|FILE.dcm loads one series (LoadDicom, with
// --series UID|INDEX when there are several); --list-series prints
//   0  1.2.3...  CT  512x512x300  0.70x0.70x1.25 mm  300 files  patient ...
// per series and exits 0. --series or --list-series with a --volume that is
// not DICOM is a bad option (exit 2). A series' Window Center/Width is the
// default window (ChooseLook) unless --preset, --tf or --window is given.
//
// Devices: --list-devices prints every Vulkan device (index, name, type,
// driver) and exits 0; --device NAME|INDEX picks one (name substring or index).
//
//   int main(int argc, char** argv) { return cvbar::RenderAppMain(argc, argv); }
//
// Poses (client/render/pose_input.h): --head, --connect (predicted to the
// display time now + --latency ms, eyes from the daemon's eye objects, a
// lost connection keeps the last pose and reconnects in the background), or
// --poses FILE.jsonl (a cvbar-trackd --dump-poses file, frame by frame).
//
// RenderAppMain() is ParseRenderAppArgs() (the shared server/base/cli.h
// layer: --help exits 0, a bad option is one line and exit 2), then
// RunRenderApp(). It catches SIGINT, SIGTERM and SIGHUP: the run stops before
// the next frame, saying so in one line, with every sink closed (the shm
// object removed), and exits 128 + the signal (130, 143, 129); a second
// signal ends it at once.
//
// --sink display: closing a window (the window manager's close button, a
// WM_DELETE_WINDOW message, the window destroyed) ends the run cleanly: the
// exit lines, then "cvbar-render: the window was closed after N frames" on
// stderr, exit 0. --timing FILE.csv writes every shown frame's times, one
// row each (TimingCsv, render_app_compose.h).
//
// The pieces: this header and render_app.cc (options, signals, exit codes),
// render_app_compose.h (the parts built from the options), and in the
// cvbar_render library frame_loop.h (the frames, the overlay text, the
// --target-fps controller) and run_report.h (the numbers and exit lines).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "client/display/direct_display.h"
#include "client/display/swapchain.h"
#include "client/render/dvr_stage.h"
#include "client/render/frame_loop.h"
#include "client/render/output_sink.h"
#include "client/render/pose_input.h"
#include "client/render/render_stage.h"
#include "client/render/volume_renderer.h"
#include "client/volume/transfer_function.h"
#include "client/volume/volume.h"
#include "server/base/status.h"

namespace cvbar {

struct RenderAppOptions {
  bool help = false;
  // Pose source: a fixed head position, or the pose service.
  std::optional<Eigen::Vector3d> head;  // metres, world frame
  std::string connect = "127.0.0.1:7700";
  std::string token_file;  // --token-file: the pose service's token (else $CVBAR_TOKEN)
  std::string object = "head";
  int pose_timeout_ms = 1000;  // wait for the first PoseFrame; later ones never block
  std::string poses_path;      // --poses FILE.jsonl: frame k from the dump's k-th step
  // --latency: each frame's head pose is predicted to now + this (ms).
  double latency_ms = 16;
  bool overlay = false;  // --overlay: status panel in each output's top-left corner
  // Volume.
  std::string volume_path = kDefaultVolumePath;
  std::optional<RawVolumeSpec> raw;  // set by --raw-dims; path is volume_path
  // DICOM (client/volume/dicom_reader.h): --series UID|INDEX picks one series
  // of a folder or DICOMDIR (DicomLoadOptions::series; "" its only one);
  // --list-series prints one DicomSeriesLine per series and exits 0.
  std::string series;
  bool list_series = false;
  double volume_scale = 1.0;
  Eigen::Vector3d volume_center = Eigen::Vector3d::Zero();
  // Head path: "" (fixed --head or the pose stream) or "orbit".
  std::string head_path;
  // --hold-after N: the orbit stops at frame N (the head holds still), so a
  // brick store's refinement after the movement is measured. -1: never.
  int hold_after = -1;
  // Brick stores (--volume X.cvbs): budgets in MiB (0: the default rule
  // of PagedVolumeOptions for the GPU) and the screen-space error.
  double ram_budget_mib = 512;
  double gpu_budget_mib = 0;
  double upload_budget_mib = 32;
  double pixel_error = 1.0;
  // --complete-timeout: a still picture (above) waits at most this long
  // per frame for the complete view; 0: write at once. Seconds, [0, 3600].
  double complete_timeout_s = 30;
  // Output.
  int frames = 1;
  SinkKind sink = SinkKind::kPng;
  std::string out_dir = "out";  // png: directory; raw: file, pipe or FIFO ("-" stdout)
  int width = 640;
  int height = 480;
  // Canvas: 0 = from the server's ServerInfo, else 0.4 x 0.3 m.
  double canvas_width_m = 0;
  double canvas_height_m = 0;
  double ipd_m = 0.064;
  DvrOptions dvr;
  // Projectors (at most one of the two).
  std::string config_path;  // --config render.yaml
  std::string canvas_path;  // --canvas canvas.yml, DefaultScreenConfig()
  // Vulkan device.
  bool list_devices = false;
  std::string device;                       // NAME substring or INDEX; "" the default rule
  DvrMethod method = DvrMethod::kRaymarch;  // --method raymarch|slices
  // Adaptive sampling: 0 = fixed sampling, else the stereo frame rate to hold.
  double target_fps = 0;
  // Refinement (DvrOptions::refine) of strided rays: --refine on|off (on
  // by default; it acts with --target-fps or --ray-stride > 1), and the
  // fixed sampling's stride (--ray-stride K).
  bool refine = true;
  int ray_stride = 1;
  // Appearance (client/volume/transfer_function.h): --preset, --tf, --window.
  LookOptions look;
  // Clipping: a fixed plane (--clip-plane) or one a tracked tool carries
  // (--clip-object NAME, from the pose stream or dump; see ClipPlaneFromTool).
  std::optional<ClipPlane> clip_plane;
  std::string clip_object;
  // The light of --shading: a fixed one (--light X,Y,Z, world metres) or one
  // a tracked object carries (--light-object NAME, from the pose stream or
  // dump, predicted like the head); neither: the headlight.
  std::optional<Eigen::Vector3d> light;
  std::string light_object;
  // --sink display (client/render/display_sink.h).
  std::string display_backend = "auto";           // --display auto|x11|wayland|direct
  PresentMode present_mode = PresentMode::kFifo;  // --present-mode (an output's `present` wins)
  std::vector<std::string> screens;               // --screen A,B: output i covers screen i
  int window_x = 0, window_y = 0;  // --window-at: output 0's window, the rest right of it
  DirectDisplayOptions direct;     // --direct-acquire, --drm-device
  bool list_displays = false;      // --list-displays: print them and exit
  bool late_latch = true;          // --late-latch on|off
  double refresh_hz = 60;  // --refresh-hz: the virtual refresh of a display without vblank times
  // --late-correction off|auto|front|centre|back|M (metres in front of the canvas).
  std::string late_correction = "auto";
  std::string timing_path;  // --timing FILE.csv: every shown frame's times
  // --frame-lock HZ: frame k shown at the daemon clock's k / HZ (needs
  // --connect); 0: no lock. --swap-barrier GROUP:N: and released together
  // with the other N - 1 renderers of GROUP.
  double frame_lock_hz = 0;
  std::string barrier_group;
  int barrier_members = 0;

  // Names the wrong option ("--frames: must be >= 1").
  Status Check() const;
};

// --late-correction: off, a depth named after the volume's box (auto: its
// front for composite rendering, where the first opaque surface is, off
// for mip), or metres in front of the canvas.
struct LateCorrectionChoice {
  enum Kind { kOff, kAuto, kFront, kCentre, kBack, kMetres } kind = kAuto;
  double metres = 0;  // kMetres
};
// kInvalidArgument "'x' is not off|auto|front|centre|back or metres in [-1, 1]".
Result<LateCorrectionChoice> ParseLateCorrection(const std::string& text);

// --list-displays: the X RandR outputs ($DISPLAY), the Wayland outputs
// ($WAYLAND_DISPLAY) and every Vulkan device's VK_KHR_display displays, one
// per line, each section saying when there are none or why not
// (render_app_displays.cc).
Result<std::string> ListDisplays();

// ClipPlaneFromTool(), the --clip-object plane, is the frame loop's
// (client/render/frame_loop.h).

// --head-path orbit: the head at frame f of a repeatable path in front of
// the canvas (metres): a horizontal figure of eight 0.6 m out, period 240
// frames (client/view/head_path.h, OrbitHeadAtFrame). With --hold-after N,
// frames after N stay at frame N's position.
Eigen::Vector3d OrbitHeadPosition(int frame);

// Parses argv (argv[0] is skipped) and runs Check(). kInvalidArgument naming
// the option ("--frames: 'x' is not an integer"); with --help, help = true
// and nothing else is parsed.
Result<RenderAppOptions> ParseRenderAppArgs(int argc, const char* const* argv);
// The --help text, one line per option with its default.
std::string RenderAppUsage();
// Runs the whole thing; returns the process exit code (0 ok, 1 runtime
// failure reported as one line on stderr, 2 bad options).
int RunRenderApp(const RenderAppOptions& options);
// cvbar-render's main: CVBAR_LOG, the command line, RunRenderApp(). "cvbar-
// render: --flag: what is wrong (see --help)" and 2 on a bad option.
int RenderAppMain(int argc, const char* const* argv);

}  // namespace cvbar
