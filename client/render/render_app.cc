// cvbar-render's command line (render_app.h): the options and their
// checks, the signals, and RunRenderApp: the run composed from the options
// (render_app_compose.h), the frame loop over it (frame_loop.h), the exit
// lines (run_report.h) and the exit codes.
#include "client/render/render_app.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <vector>

#include "client/render/frame_loop.h"
#include "client/render/output_sink.h"
#include "client/render/render_app_compose.h"
#include "client/render/run_report.h"
#include "client/volume/dicom_reader.h"
#include "server/base/cli.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

// cvbar-render's command line bound to *o. The raw volume's spec is kept in
// *raw until the end, when --volume is known; --raw-dims sets *have_raw.
cli::CommandLine RenderCommandLine(RenderAppOptions* o, RawVolumeSpec* raw, bool* have_raw) {
  auto positive = [](double* out) {
    return [out](const std::string& text) {
      CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, out));
      return *out > 0 ? OkStatus() : InvalidArgument("must be > 0");
    };
  };
  auto OnOff = [](bool* out) {
    return [out](const std::string& text) {
      if (text != "on" && text != "off") return InvalidArgument("'" + text + "' is not on or off");
      *out = text == "on";
      return OkStatus();
    };
  };
  cli::CommandLine cl("cvbar-render",
                      "Headless Vulkan stereo volume renderer: one PNG per eye per frame.");
  cl.options()
      .Value("connect", "HOST:PORT", "pose service of cvbar-trackd (default 127.0.0.1:7700)",
             [o](const std::string& text) {
               cli::HostPort endpoint;
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &endpoint));
               o->connect = text;
               return OkStatus();
             })
      .Value("token-file", &o->token_file, "FILE",
             "pose service token: the first token in FILE (default: $CVBAR_TOKEN)")
      .Value("object", &o->object, "NAME",
             "tracked object that is the viewer's head (default head)")
      .Value("head", &o->head, "X,Y,Z", "fixed head position in metres; no pose service needed")
      .Value("pose-timeout-ms", &o->pose_timeout_ms, "N",
             "wait for the first pose before rendering (default 1000)")
      .Value("poses", &o->poses_path, "FILE.jsonl",
             "replay a cvbar-trackd --dump-poses file: frame k is its k-th step")
      .Value("latency", &o->latency_ms, "MS",
             "predict the streamed head pose to now + MS (default 16)")
      .Flag("overlay", &o->overlay,
            "status panel (frame rate, pose age, tracked, warnings) in each\n"
            "output's top-left corner")
      .Value("volume", &o->volume_path, "PATH",
             "NIfTI-1 .nii/.nii.gz, NRRD, DICOM folder/DICOMDIR/file, raw file\n"
             "or cvbar-brick store (.cvbs) (default " +
                 std::string(kDefaultVolumePath) + ")")
      .Value("series", &o->series, "UID|INDEX",
             "DICOM --volume: the series to load, by Series Instance UID or\n"
             "--list-series index (default: the only one)")
      .Flag("list-series", &o->list_series,
            "list the DICOM series of --volume (patient, study, description,\n"
            "modality, size, spacing) and exit")
      .Value("ram-budget", "MIB", "brick store: decoded bricks in RAM (default 512)",
             positive(&o->ram_budget_mib))
      .Value("gpu-budget", "MIB",
             "brick store: brick pool and page table on the GPU (default: half\n"
             "the VK_EXT_memory_budget heap budget, else 256)",
             positive(&o->gpu_budget_mib))
      .Value("upload-budget", "MIB", "brick store: bricks uploaded per frame (default 32)",
             positive(&o->upload_budget_mib))
      .Value("pixel-error", "PX",
             "brick store: voxel footprint allowed before a finer level is\nneeded (default 1)",
             positive(&o->pixel_error))
      .Value("complete-timeout", &o->complete_timeout_s, "S",
             "brick store, png or raw-file sink, fixed --head: wait up to S s for\n"
             "the complete view before writing a frame (default 30; 0: no wait)")
      .Value("raw-dims", "X,Y,Z", "read --volume as raw voxels of these dims",
             [raw, have_raw](const std::string& text) {
               Eigen::Vector3d d;
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &d));
               for (int a = 0; a < 3; ++a) {
                 if (d[a] != std::floor(d[a]) || d[a] < 1 || d[a] > (1 << 20))
                   return InvalidArgument("'" + text + "' is not X,Y,Z voxel counts");
                 raw->dims[a] = static_cast<int>(d[a]);
               }
               *have_raw = true;
               return OkStatus();
             })
      .Value("raw-type", "T", "raw voxel type u8|i16|u16|f32|rgb8|rgba8 (default u8)",
             [raw](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(raw->type, ParseVoxelType(text));
               return OkStatus();
             })
      .Value("raw-spacing-mm", "X,Y,Z", "raw voxel size in mm (default 1,1,1)",
             [raw](const std::string& text) {
               Eigen::Vector3d mm;
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &mm));
               raw->spacing_m = mm * 1e-3;
               return OkStatus();
             })
      .Flag("raw-big-endian", &raw->big_endian, "raw voxels are big-endian")
      .Value("volume-scale", &o->volume_scale, "S",
             "scale of the volume box (default 1 = real size)")
      .Value("volume-center", &o->volume_center, "X,Y,Z",
             "centre of the volume box in metres (default 0,0,0:\n"
             "half in front of, half behind the canvas)")
      .Value("frames", &o->frames, "N", "stereo frames to render (default 1)")
      .Value("hold-after", &o->hold_after, "N",
             "--head-path orbit: the head stops at frame N (default: never)")
      .Value("head-path", "PATH", "orbit: a fixed viewer on a repeatable path (no pose service)",
             [o](const std::string& text) {
               if (text != "orbit") return InvalidArgument("'" + text + "' is not orbit");
               o->head_path = text;
               return OkStatus();
             })
      .Value("sink", "KIND", "png | raw | shm | null | display (default png)",
             [o](const std::string& text) {
               Result<SinkKind> k = ParseSinkKind(text);
               if (!k.ok())
                 return InvalidArgument("'" + text + "' is not png, raw, shm, null or display");
               o->sink = *k;
               return OkStatus();
             })
      .Value("display", &o->display_backend, "B",
             "--sink display: auto (default: X11 on $DISPLAY, else Wayland), x11,\n"
             "wayland, or direct (VK_KHR_display, no window system)")
      .Value("present-mode", "M", "--sink display: fifo (vsync, default), mailbox or immediate",
             [o](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(o->present_mode, ParsePresentMode(text));
               return OkStatus();
             })
      .Value("screen", "A[,B...]",
             "--sink display: output i covers the named screen i (an X RandR output\n"
             "such as HDMI-1, a Wayland output, a VK_KHR_display display)",
             [o](const std::string& text) {
               o->screens.clear();
               std::stringstream parts(text);
               for (std::string part; std::getline(parts, part, ',');) o->screens.push_back(part);
               return OkStatus();
             })
      .Value("window-at", "X,Y",
             "--sink display: output 0's window at X,Y (the others to its right;\n"
             "default 0,0; a config's offsets are added)",
             [o](const std::string& text) {
               const size_t comma = text.find(',');
               if (comma == std::string::npos ||
                   !cli::ParseValue(text.substr(0, comma), &o->window_x).ok() ||
                   !cli::ParseValue(text.substr(comma + 1), &o->window_y).ok())
                 return InvalidArgument("'" + text + "' is not X,Y");
               return OkStatus();
             })
      .Value("direct-acquire", "HOW",
             "--display direct: take the display from the X server (xlib), from a\n"
             "DRM node (drm, see --drm-device) or not at all (none, default)",
             [o](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(o->direct.acquire, ParseDirectAcquire(text));
               return OkStatus();
             })
      .Value("drm-device", &o->direct.drm_device, "PATH",
             "--direct-acquire drm: the DRM node (default /dev/dri/card0)")
      .Flag("list-displays", &o->list_displays,
            "list the X outputs, Wayland outputs and VK_KHR_display displays and exit")
      .Value("late-latch", "on|off",
             "--sink display: sample the pose as late as the next vblank allows (on,\n"
             "default) or at the frame's start (off)",
             OnOff(&o->late_latch))
      .Value("refresh-hz", &o->refresh_hz, "F",
             "--sink display: a display that reports no vblank (lavapipe on X) is\n"
             "paced at F Hz, each present held for its vblank (default 60; 0: none)")
      .Value("late-correction", &o->late_correction, "D",
             "re-aim each eye image at the newest pose before the warp, exact for\n"
             "points at depth D: off, auto (default: the volume's front for\n"
             "composite, off for mip), front, centre, back, or metres from the canvas")
      .Value("frame-lock", &o->frame_lock_hz, "HZ",
             "show frame k at k / HZ s on cvbar-trackd's clock, like every renderer\n"
             "of the same rate (needs --connect; default 0: no lock)")
      .Value("swap-barrier", "GROUP:N",
             "--frame-lock: present each frame once all N renderers of GROUP have\n"
             "rendered it, or at its display time (a member that falls behind drops it)",
             [o](const std::string& text) {
               const size_t colon = text.rfind(':');
               if (colon == std::string::npos || colon == 0 ||
                   !cli::ParseValue(text.substr(colon + 1), &o->barrier_members).ok())
                 return InvalidArgument("'" + text + "' is not GROUP:N");
               o->barrier_group = text.substr(0, colon);
               return OkStatus();
             })
      .Value("timing", &o->timing_path, "FILE",
             "--sink display: write every shown frame's times (CSV, ns)")
      .Value("out", &o->out_dir, "PATH",
             "png: output directory; raw: file, pipe or FIFO, - = stdout; shm:\n"
             "shared-memory name (/dev/shm/NAME) (default out)")
      .Value("target-fps", &o->target_fps, "F",
             "adaptive sampling: hold F stereo frames/s (default 0 = fixed sampling)")
      .Value("refine", "on|off",
             "with --target-fps or --ray-stride: trace a different pixel of each\n"
             "block every frame and reuse the previous frames' (reprojected), so a\n"
             "still view converges to the full-quality picture (on, default); off:\n"
             "one ray per block, upscaled by nearest",
             OnOff(&o->refine))
      .Value("ray-stride", &o->ray_stride, "K",
             "fixed sampling: one ray per K x K pixels a frame (default 1; at most\n"
             "4 refining, 8 with --refine off)")
      .Value("width", &o->width, "W", "pixels per eye (default 640)")
      .Value("height", &o->height, "H", "pixels per eye (default 480)")
      .Value("canvas-width", "M", "canvas width in metres (default: from the server, else 0.4)",
             positive(&o->canvas_width_m))
      .Value("canvas-height", "M", "canvas height in metres (default: from the server, else 0.3)",
             positive(&o->canvas_height_m))
      .Value("ipd", &o->ipd_m, "M", "interpupillary distance in metres (default 0.064)")
      .Value("step", &o->dvr.step_voxels, "V", "ray step in voxels (default 1)")
      .Value("method", "M",
             "raymarch (compute ray marcher) or slices (view-aligned texture\n"
             "slices, graphics pipeline); default raymarch",
             [o](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(o->method, ParseDvrMethod(text));
               return OkStatus();
             })
      .Flag(
          "no-skip", [o] { o->dvr.empty_space_skipping = false; }, "disable empty-space skipping")
      .Flag("shading", &o->dvr.shading,
            "gradient shading (slower), lit from the eye (headlight) unless\n"
            "--light or --light-object places the light")
      .Value("mode", "MODE",
             "composite (default) or mip: maximum intensity projection (ray marcher)",
             [o](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(o->dvr.mode, ParseDvrMode(text));
               return OkStatus();
             })
      .Value("clip-plane", "X,Y,Z,NX,NY,NZ",
             "cut the volume away beyond the plane through X,Y,Z (m) with normal N",
             [o](const std::string& text) {
               std::vector<double> v;
               std::stringstream parts(text);
               bool ok = true;
               for (std::string part; std::getline(parts, part, ',');) {
                 v.push_back(0);
                 ok = ok && cli::ParseValue(part, &v.back()).ok();
               }
               if (!ok || v.size() != 6 || !(Eigen::Vector3d(v[3], v[4], v[5]).norm() > 1e-9))
                 return InvalidArgument("'" + text + "' is not X,Y,Z,NX,NY,NZ with a nonzero N");
               o->clip_plane = ClipPlane{Eigen::Vector3d(v[0], v[1], v[2]),
                                         Eigen::Vector3d(v[3], v[4], v[5]).normalized()};
               return OkStatus();
             })
      .Value("clip-object", &o->clip_object, "NAME",
             "tracked tool whose pose carries the clipping plane (--connect or\n"
             "--poses): a rigid body cuts along its +z axis, a point faces the viewer")
      .Value("light", &o->light, "X,Y,Z",
             "--shading: a positional light at X,Y,Z (world metres) instead of\n"
             "the headlight")
      .Value("light-object", "NAME",
             "--shading: tracked object carrying the light (--connect or --poses):\n"
             "its position (rigid body or point), predicted like the head",
             [o](const std::string& text) {
               if (text.empty()) return InvalidArgument("must name an object");
               o->light_object = text;
               return OkStatus();
             })
      .Value("canvas", &o->canvas_path, "FILE",
             "canvas file of cvbar-calib canvas: render its usable area and warp\n"
             "into its projectors (2 projectors: p0 left eye, p1 right; else both\n"
             "eyes per projector)")
      .Value("config", &o->config_path, "FILE",
             "screens and projectors (YAML: canvas, outputs with projector, eye,\n"
             "offset, size; see client/render/README.md)")
      .Flag("list-devices", &o->list_devices, "list the Vulkan devices and exit")
      .Value("device", &o->device, "NAME|INDEX",
             "Vulkan device by name substring or --list-devices index (default:\n"
             "discrete GPU, else integrated, else CPU)")
      .Value("preset", "NAME",
             "transfer function: auto (from the histogram; default), mri-head,\n"
             "mri-brain, ct-soft-tissue, ct-bone",
             [o](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(o->look.preset, ParseTfPreset(text));
               return OkStatus();
             })
      .Value("tf", &o->look.tf_path, "FILE",
             "transfer function table: lines 'value r g b a'\n"
             "(see client/render/README.md, Appearance)")
      .Value("window", "LO,HI", "data values the transfer function spans (default: preset's)",
             [o](const std::string& text) {
               const size_t comma = text.find(',');
               double lo = 0, hi = 0;
               if (comma == std::string::npos ||
                   !cli::ParseValue(text.substr(0, comma), &lo).ok() ||
                   !cli::ParseValue(text.substr(comma + 1), &hi).ok())
                 return InvalidArgument("'" + text + "' is not LO,HI");
               if (!(lo < hi)) return InvalidArgument("'" + text + "': need LO < HI");
               o->look.window = std::array<double, 2>{lo, hi};
               return OkStatus();
             })
      .Value("log-level", "SPEC", "error|warn|info|debug, per module: info,render=debug",
             cli::ParseLogLevel);
  return cl;
}

// SIGINT, SIGTERM and SIGHUP (RenderAppMain) end the frame loop before the
// next frame and RunRenderApp returns 128 + the signal, so every destructor
// runs (the shm sink removes /dev/shm/NAME). SA_RESETHAND: a second signal
// ends the process at once.
std::atomic<int> g_stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);  // async-signal-safe
void OnStopSignal(int signo) { g_stop_signal.store(signo, std::memory_order_relaxed); }
void CatchStopSignals() {
  struct sigaction sa = {};
  sa.sa_handler = OnStopSignal;
  sa.sa_flags = SA_RESETHAND | SA_RESTART;
  sigemptyset(&sa.sa_mask);
  for (int signo : {SIGINT, SIGTERM, SIGHUP}) sigaction(signo, &sa, nullptr);
}

}  // namespace

Result<cli::HostPort> ParseConnect(const std::string& text) {
  cli::HostPort endpoint;
  if (Status s = cli::ParseValue(text, &endpoint); !s.ok())
    return InvalidArgument("--connect: " + s.message());
  return endpoint;
}

Status RenderAppOptions::Check() const {
  if (frames < 1) return InvalidArgument("--frames: must be >= 1");
  if (width < 1 || width > 16384) return InvalidArgument("--width: must be in [1, 16384]");
  if (height < 1 || height > 16384) return InvalidArgument("--height: must be in [1, 16384]");
  if (canvas_width_m < 0) return InvalidArgument("--canvas-width: must be > 0");
  if (canvas_height_m < 0) return InvalidArgument("--canvas-height: must be > 0");
  if ((canvas_width_m > 0) != (canvas_height_m > 0)) {
    return InvalidArgument("--canvas-width/--canvas-height: give both or neither");
  }
  if (!(ipd_m >= 0 && ipd_m <= 0.5)) return InvalidArgument("--ipd: must be in [0, 0.5] m");
  if (!(volume_scale > 0)) return InvalidArgument("--volume-scale: must be > 0");
  if (object.empty()) return InvalidArgument("--object: must not be empty");
  if (out_dir.empty()) return InvalidArgument("--out: must not be empty");
  if (!(target_fps >= 0 && target_fps <= 1000))
    return InvalidArgument("--target-fps: must be in [0, 1000] (0 = fixed sampling)");
  if (target_fps > 0 && method == DvrMethod::kSlices)
    return InvalidArgument(
        "--target-fps: adaptive sampling is the ray marcher's (--method raymarch)");
  const int most_stride = refine ? kMaxRefineStride : DvrStage::kMaxStride;
  if (ray_stride < 1 || ray_stride > most_stride)
    return InvalidArgument("--ray-stride: must be in [1, " + std::to_string(most_stride) + "]" +
                           (refine ? " with --refine on" : ""));
  if (ray_stride > 1 && target_fps > 0)
    return InvalidArgument("--ray-stride: fixed sampling only (--target-fps picks the stride)");
  if (ray_stride > 1 && method == DvrMethod::kSlices)
    return InvalidArgument("--ray-stride: the ray marcher's (--method raymarch)");
  if (!head_path.empty() && head)
    return InvalidArgument("--head-path: give it or --head, not both");
  if (pose_timeout_ms < 1) return InvalidArgument("--pose-timeout-ms: must be >= 1");
  if (hold_after < -1) return InvalidArgument("--hold-after: must be >= 0");
  if (!(complete_timeout_s >= 0 && complete_timeout_s <= 3600))
    return InvalidArgument("--complete-timeout: must be in [0, 3600] s");
  if (hold_after >= 0 && head_path.empty())
    return InvalidArgument("--hold-after: needs --head-path orbit");
  if (head && !poses_path.empty()) return InvalidArgument("--head/--poses: give one");
  if (!head_path.empty() && !poses_path.empty())
    return InvalidArgument("--head-path/--poses: give one");
  if (!(latency_ms >= 0 && latency_ms <= 1000))
    return InvalidArgument("--latency: must be in [0, 1000] ms");
  if (head && !(head->z() > 0))
    return InvalidArgument("--head: z must be > 0 (in front of the canvas)");
  if (raw) CVBAR_RETURN_IF_ERROR(raw->Check());
  if (raw && (!series.empty() || list_series))
    return InvalidArgument(std::string(list_series ? "--list-series" : "--series") +
                           ": DICOM only, not with --raw-dims");
  if (!config_path.empty() && !canvas_path.empty())
    return InvalidArgument("--config/--canvas: give one (the config names its canvas file)");
  if ((!config_path.empty() || !canvas_path.empty()) && canvas_width_m > 0)
    return InvalidArgument("--canvas-width/--canvas-height: the canvas file gives the canvas");
  if (clip_plane && !clip_object.empty())
    return InvalidArgument("--clip-plane/--clip-object: give one");
  if (Result<DisplayBackend> b = ParseDisplayBackend(display_backend); !b.ok())
    return InvalidArgument("--display: " + b.status().message());
  if (Result<LateCorrectionChoice> d = ParseLateCorrection(late_correction); !d.ok())
    return InvalidArgument("--late-correction: " + d.status().message());
  if (!timing_path.empty() && sink != SinkKind::kDisplay)
    return InvalidArgument("--timing: needs --sink display");
  if (screens.size() > 16) return InvalidArgument("--screen: at most 16 screens");
  if (!(frame_lock_hz == 0 || (frame_lock_hz >= 1 && frame_lock_hz <= 1000)))
    return InvalidArgument("--frame-lock: must be in [1, 1000] Hz (0 = no lock)");
  if (frame_lock_hz > 0 && (head || !head_path.empty() || !poses_path.empty()))
    return InvalidArgument("--frame-lock: needs the daemon's clock (--connect)");
  if (!barrier_group.empty() && frame_lock_hz == 0)
    return InvalidArgument("--swap-barrier: needs --frame-lock");
  if (!barrier_group.empty() && (barrier_members < 1 || barrier_members > 64))
    return InvalidArgument("--swap-barrier: N must be in [1, 64]");
  if (!(refresh_hz >= 0 && refresh_hz <= 1000))
    return InvalidArgument("--refresh-hz: must be in [0, 1000] (0 = no virtual refresh)");
  if (!clip_object.empty() && (head || !head_path.empty()))
    return InvalidArgument("--clip-object: the tool's pose comes from --connect or --poses");
  if (light && !light_object.empty()) return InvalidArgument("--light/--light-object: give one");
  if ((light || !light_object.empty()) && (!dvr.shading || dvr.mode == DvrMode::kMip))
    return InvalidArgument(std::string(light ? "--light" : "--light-object") +
                           ": the light only changes gradient shading: needs --shading "
                           "(and --mode composite)");
  if (!light_object.empty() && (head || !head_path.empty()))
    return InvalidArgument("--light-object: the light's pose comes from --connect or --poses");
  if (dvr.mode == DvrMode::kMip && method == DvrMethod::kSlices)
    return InvalidArgument(
        "--mode mip: maximum intensity is the ray marcher's (--method raymarch)");
  CVBAR_RETURN_IF_ERROR(ParseConnect(connect).status());
  return dvr.Check();
}

std::string RenderAppUsage() {
  RenderAppOptions o;
  RawVolumeSpec raw;
  bool have_raw = false;
  return RenderCommandLine(&o, &raw, &have_raw).Usage();
}

Result<RenderAppOptions> ParseRenderAppArgs(int argc, const char* const* argv) {
  RenderAppOptions o;
  RawVolumeSpec raw;
  bool have_raw = false;
  CVBAR_ASSIGN_OR_RETURN(const cli::CommandLine::Parsed parsed,
                         RenderCommandLine(&o, &raw, &have_raw).Parse(argc, argv));
  if (parsed.help) {
    o.help = true;
    return o;
  }
  if (have_raw) {
    raw.path = o.volume_path;
    o.raw = raw;
  }
  CVBAR_RETURN_IF_ERROR(o.Check());
  return o;
}

int RenderAppMain(int argc, const char* const* argv) {
  InitLogFromEnv();
  Result<RenderAppOptions> options = ParseRenderAppArgs(argc, argv);
  if (!options.ok()) return cli::UsageError("cvbar-render", options.status());
  if (options->help) {
    std::fputs(RenderAppUsage().c_str(), stdout);
    return 0;
  }
  CatchStopSignals();
  return RunRenderApp(*options);
}

int RunRenderApp(const RenderAppOptions& options) {
  if (Status s = options.Check(); !s.ok()) {
    std::fprintf(stderr, "cvbar-render: %s\n", s.message().c_str());
    return 2;
  }
  auto fail = [](const Status& s) {
    std::fprintf(stderr, "cvbar-render: %s\n", s.message().c_str());
    return 1;
  };
  if (options.list_displays) {
    Result<std::string> text = ListDisplays();
    if (!text.ok()) return fail(text.status());
    std::fputs(text->c_str(), stdout);
    return 0;
  }
  // --series and --list-series name a DICOM --volume: anything else is a bad
  // option (exit 2), found here because telling needs the file.
  if ((!options.series.empty() || options.list_series) && !IsDicomPath(options.volume_path)) {
    std::fprintf(stderr, "cvbar-render: %s: %s is not a DICOM folder, DICOMDIR or file\n",
                 options.list_series ? "--list-series" : "--series", options.volume_path.c_str());
    return 2;
  }
  if (options.list_series) {
    Result<std::vector<DicomSeriesInfo>> series = ListDicomSeries(options.volume_path);
    if (!series.ok()) return fail(series.status());
    for (size_t i = 0; i < series->size(); ++i)
      std::printf("%s\n", DicomSeriesLine(static_cast<int>(i), (*series)[i]).c_str());
    return 0;
  }
  if (options.list_devices) {
    Result<VulkanInstance> instance = VulkanInstanceBuilder().AppName("cvbar-render").Build();
    if (!instance.ok()) return fail(instance.status());
    Result<std::vector<PhysicalDeviceInfo>> devices = ListPhysicalDevices(*instance);
    if (!devices.ok()) return fail(devices.status());
    if (devices->empty())
      return fail(
          Unavailable("no Vulkan device (looked for the Vulkan loader's drivers; is Mesa "
                      "lavapipe (mesa-vulkan-drivers) installed?)"));
    std::fputs(FormatPhysicalDevices(*devices).c_str(), stdout);
    return 0;
  }
  Result<RenderRun> run = ComposeRenderRun(options);
  if (!run.ok()) return fail(run.status());
  run->loop.stop = &g_stop_signal;
  Result<FrameLoopEnd> end = RunFrameLoop(run->loop, run->parts, &run->report);
  if (!end.ok()) return fail(end.status());
  // The frames shown so far, also when a signal or a closed window ended the run.
  if (run->timing) {
    if (Status s = run->timing->Finish(); !s.ok()) return fail(s);
  }
  if (end->stopped) {
    const int signo = g_stop_signal.load(std::memory_order_relaxed);
    std::fprintf(stderr, "cvbar-render: %s: stopped after %d frames\n", strsignal(signo),
                 end->frames);
    return 128 + signo;
  }
  // A window closed before the first frame leaves no figures to report.
  if (!end->closed || end->frames > 0) std::fputs(FormatRunReport(run->report).c_str(), stdout);
  // A closed window is the user's way to end a display run: a clean end.
  if (end->closed)
    std::fprintf(stderr, "cvbar-render: the window was closed after %d frames\n", end->frames);
  return 0;
}

}  // namespace cvbar
