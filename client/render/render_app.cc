#include "client/render/render_app.h"

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <vector>

#include "client/brick/brick_levels.h"
#include "client/brick/brick_store.h"
#include "client/pose/pose_client.h"
#include "client/render/output_sink.h"
#include "client/render/overlay_stage.h"
#include "client/render/paged_volume_source.h"
#include "client/render/pose_input.h"
#include "client/render/screen_config.h"
#include "client/render/volume_renderer.h"
#include "client/render/warp_stage.h"
#include "server/base/cli.h"
#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

constexpr double kDefaultCanvasWidthM = 0.4;
constexpr double kDefaultCanvasHeightM = 0.3;
// Where the head is assumed until the tracker reports it.
const Eigen::Vector3d kDefaultHead(0.0, 0.0, 0.6);

// "--connect: 'x' is not HOST:PORT".
Result<cli::HostPort> ParseConnect(const std::string& text) {
  cli::HostPort endpoint;
  if (Status s = cli::ParseValue(text, &endpoint); !s.ok())
    return InvalidArgument("--connect: " + s.message());
  return endpoint;
}

// cvbar-render's command line bound to *o. The raw volume's spec is kept in
// *raw until the end, when --volume is known; --raw-dims sets *have_raw.
cli::CommandLine RenderCommandLine(RenderAppOptions* o, RawVolumeSpec* raw, bool* have_raw) {
  auto positive = [](double* out) {
    return [out](const std::string& text) {
      CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, out));
      return *out > 0 ? OkStatus() : InvalidArgument("must be > 0");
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
             "NIfTI-1 .nii/.nii.gz, raw file or cvbar-brick store (.cvbs)\n(default " +
                 std::string(kDefaultVolumePath) + ")")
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
      .Value("sink", "KIND", "png | raw | shm | null (default png)",
             [o](const std::string& text) {
               Result<SinkKind> k = ParseSinkKind(text);
               if (!k.ok()) return InvalidArgument("'" + text + "' is not png, raw, shm or null");
               o->sink = *k;
               return OkStatus();
             })
      .Value("out", &o->out_dir, "PATH",
             "png: output directory; raw: file, pipe or FIFO, - = stdout; shm:\n"
             "shared-memory name (/dev/shm/NAME) (default out)")
      .Value("target-fps", &o->target_fps, "F",
             "adaptive sampling: hold F stereo frames/s (default 0 = fixed sampling)")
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
      .Flag("shading", &o->dvr.shading, "gradient headlight shading (slower)")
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

// --head-path orbit: a fixed viewer moved along OrbitHeadPosition, frame by
// frame (repeatable, so runs compare).
class OrbitPoseInput final : public PoseInput {
 public:
  OrbitPoseInput(double ipd_m, int hold_after) : ipd_m_(ipd_m), hold_after_(hold_after) {}
  Result<ViewerPose> Sample(uint64_t frame_index, int64_t t_display_ns) override {
    int f = static_cast<int>(frame_index);
    if (hold_after_ >= 0) f = std::min(f, hold_after_);
    return FixedPoseInput(OrbitHeadPosition(f), ipd_m_).Sample(frame_index, t_display_ns);
  }
  std::string Describe() const override { return "--head-path orbit"; }

 private:
  double ipd_m_;
  int hold_after_ = -1;
};

// The pose input of --head, --poses or --connect; *canvas_w/h from the
// server's Hello when it gives them.
Result<std::unique_ptr<PoseInput>> OpenPoseInput(const RenderAppOptions& o, double* canvas_w,
                                                 double* canvas_h) {
  if (o.head) return std::unique_ptr<PoseInput>(new FixedPoseInput(*o.head, o.ipd_m));
  if (!o.head_path.empty())
    return std::unique_ptr<PoseInput>(new OrbitPoseInput(o.ipd_m, o.hold_after));
  PoseInputOptions pi;
  pi.object = o.object;
  pi.ipd_m = o.ipd_m;
  pi.default_head = kDefaultHead;
  pi.tool = o.clip_object;
  if (!o.poses_path.empty()) {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<ReplayPoseInput> replay,
                           ReplayPoseInput::Load(o.poses_path, pi));
    return std::unique_ptr<PoseInput>(std::move(replay));
  }
  PoseClient::Options po;
  CVBAR_ASSIGN_OR_RETURN(const cli::HostPort endpoint, ParseConnect(o.connect));
  po.host = endpoint.host;
  po.port = endpoint.port;
  po.client_name = "cvbar-render";
  CVBAR_ASSIGN_OR_RETURN(po.token, ReadClientToken(o.token_file));
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<StreamPoseInput> stream, StreamPoseInput::Create(po, pi));
  const ServerInfo& info = stream->server_info();
  if (info.canvas_width_m > 0 && info.canvas_height_m > 0) {
    *canvas_w = info.canvas_width_m;
    *canvas_h = info.canvas_height_m;
  }
  if (!stream->WaitForPose(o.pose_timeout_ms)) {
    CVBAR_LOG(kWarn, "render", "no pose of '%s' within %d ms; starting from (%.2f, %.2f, %.2f)",
              o.object.c_str(), o.pose_timeout_ms, kDefaultHead.x(), kDefaultHead.y(),
              kDefaultHead.z());
  }
  return std::unique_ptr<PoseInput>(std::move(stream));
}

// Passes images on and measures the covered share of every 8th frame (the
// share of output pixels the volume made non-black).
class CoverageTap : public OutputSink {
 public:
  explicit CoverageTap(OutputSink* next) : next_(next) {}
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override {
    if (frame.index % 8 == 0) {
      sum_ += ComputeImageStats(image).coverage;
      ++count_;
    }
    return next_->Consume(frame, viewport, image);
  }
  Status EndFrame(const StereoFrame& frame) override { return next_->EndFrame(frame); }
  double coverage() const { return count_ > 0 ? sum_ / count_ : 0; }

 private:
  OutputSink* next_;
  double sum_ = 0;
  int count_ = 0;
};

// CPU seconds of the whole process (all llvmpipe threads): on a shared
// machine steadier than wall time.
double ProcessCpuSeconds() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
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

Eigen::Vector3d OrbitHeadPosition(int frame) {
  constexpr double kTwoPi = 6.283185307179586;
  const double theta = kTwoPi * (frame % 240) / 240.0;
  return {0.12 * std::sin(theta), 0.04 * std::sin(2 * theta), 0.6 + 0.05 * std::cos(theta)};
}

ClipPlane ClipPlaneFromTool(const ToolPose& tool, const Eigen::Vector3d& viewer_in_world) {
  ClipPlane plane;
  plane.point_in_world = tool.position_in_world;
  Eigen::Vector3d n = tool.dof >= 6
                          ? Eigen::Vector3d(tool.world_from_tool * Eigen::Vector3d::UnitZ())
                          : Eigen::Vector3d(viewer_in_world - tool.position_in_world);
  plane.normal_in_world = n.norm() > 1e-9 ? n.normalized() : Eigen::Vector3d::UnitZ();
  return plane;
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
  if (!config_path.empty() && !canvas_path.empty())
    return InvalidArgument("--config/--canvas: give one (the config names its canvas file)");
  if ((!config_path.empty() || !canvas_path.empty()) && canvas_width_m > 0)
    return InvalidArgument("--canvas-width/--canvas-height: the canvas file gives the canvas");
  if (clip_plane && !clip_object.empty())
    return InvalidArgument("--clip-plane/--clip-object: give one");
  if (!clip_object.empty() && (head || !head_path.empty()))
    return InvalidArgument("--clip-object: the tool's pose comes from --connect or --poses");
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
  // Projectors: the canvas file and the warp maps, before the volume.
  std::optional<Screens> screens;
  if (!options.config_path.empty() || !options.canvas_path.empty()) {
    auto load = [&options]() -> Result<Screens> {
      if (options.canvas_path.empty()) {
        CVBAR_ASSIGN_OR_RETURN(const ScreenConfig config, LoadScreenConfig(options.config_path));
        return LoadScreens(config);
      }
      return LoadDefaultScreens(options.canvas_path);
    };
    Result<Screens> s = load();
    if (!s.ok()) return fail(s.status());
    screens = std::move(s).value();
  }

  // Cheap checks first: a missing daemon or an unwritable output directory is
  // reported before the volume is read and the device is set up.
  double canvas_w = kDefaultCanvasWidthM, canvas_h = kDefaultCanvasHeightM;
  Result<std::unique_ptr<PoseInput>> poses = OpenPoseInput(options, &canvas_w, &canvas_h);
  if (!poses.ok()) return fail(poses.status());
  // A raw-frame reader that goes away must end the run with a one-line
  // error (EPIPE from the write), not kill the process with SIGPIPE.
  if (options.sink == SinkKind::kRaw) std::signal(SIGPIPE, SIG_IGN);
  Result<std::unique_ptr<OutputSink>> sink = CreateSink(options.sink, options.out_dir);
  if (!sink.ok()) return fail(sink.status());
  CoverageTap tap(sink->get());
  // A brick store: opened (mmap), its finest level of at most 64 M voxels read
  // for the look, then dropped (the RAM budget is the cache's).
  std::shared_ptr<const BrickStore> store;
  if (!options.raw && IsBrickStorePath(options.volume_path)) {
    Result<std::unique_ptr<BrickStore>> opened = BrickStore::Open(options.volume_path);
    if (!opened.ok()) return fail(opened.status());
    store = std::move(opened).value();
  }
  Result<Volume> volume = store         ? ReadLookLevel(*store)
                          : options.raw ? LoadRawVolume(*options.raw)
                                        : LoadVolume(options.volume_path);
  if (!volume.ok()) return fail(volume.status());
  if (options.canvas_width_m > 0) {
    canvas_w = options.canvas_width_m;
    canvas_h = options.canvas_height_m;
  }
  if (screens) {
    canvas_w = screens->rect.x1 - screens->rect.x0;
    canvas_h = screens->rect.y1 - screens->rect.y0;
  }
  CVBAR_LOG(kInfo, "render", "canvas %.3f x %.3f m, head from %s", canvas_w, canvas_h,
            (*poses)->Describe().c_str());

  RendererOptions ro;
  ro.viewports = screens ? static_cast<int>(screens->config.outputs.size()) : 2;
  ro.width_px = options.width;
  ro.height_px = options.height;
  ro.dvr = options.dvr;
  ro.device = options.device;
  ro.method = options.method;
  Result<Look> look = ChooseLook(*volume, options.look);
  if (!look.ok()) return fail(look.status());
  std::printf("render: %s\n", look->Describe().c_str());
  if (store) *volume = Volume();
  PagedVolumeSource* paged = nullptr;  // owned by the renderer
  Result<std::unique_ptr<VolumeRenderer>> renderer = Internal("no renderer");
  if (store) {
    PagedVolumeOptions po;
    po.ram_budget_bytes = size_t(options.ram_budget_mib * 1048576.0);
    po.gpu_budget_bytes = size_t(options.gpu_budget_mib * 1048576.0);
    po.upload_budget_bytes = size_t(options.upload_budget_mib * 1048576.0);
    po.pixel_error = options.pixel_error;
    renderer = VolumeRenderer::Create(
        ro,
        [&](const VulkanDevice& device) -> Result<std::unique_ptr<VolumeSource>> {
          CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PagedVolumeSource> src,
                                 PagedVolumeSource::Create(device, store, po));
          paged = src.get();
          return std::unique_ptr<VolumeSource>(std::move(src));
        },
        look->tf);
  } else {
    renderer = VolumeRenderer::Create(ro, std::move(volume).value(), look->tf);
  }
  if (!renderer.ok()) return fail(renderer.status());
  WarpStage* warp = nullptr;  // owned by the renderer
  if (screens) {
    Result<std::unique_ptr<WarpStage>> stage =
        WarpStage::Create((*renderer)->device(), screens->maps, screens->rect);
    if (!stage.ok()) return fail(stage.status());
    warp = stage->get();
    if (Status s = (*renderer)->AppendStage(std::move(stage).value()); !s.ok()) return fail(s);
    for (size_t i = 0; i < screens->config.outputs.size(); ++i) {
      const ScreenOutput& o = screens->config.outputs[i];
      CVBAR_LOG(kInfo, "render", "output %zu: projector %d, %s eye, %dx%d at +%d+%d", i,
                o.projector, EyeName(o.eye), screens->maps[i].width_px, screens->maps[i].height_px,
                o.offset_x_px, o.offset_y_px);
    }
  }

  OverlayStage* overlay = nullptr;  // owned by the renderer; the last stage
  if (options.overlay) {
    Result<std::unique_ptr<OverlayStage>> stage = OverlayStage::Create((*renderer)->device());
    if (!stage.ok()) return fail(stage.status());
    overlay = stage->get();
    if (Status s = (*renderer)->AppendStage(std::move(stage).value()); !s.ok()) return fail(s);
  }

  StereoRigOptions rig;
  rig.canvas = screens ? screens->rect.Geometry() : CanvasGeometry::Centered(canvas_w, canvas_h);
  rig.width_px = options.width;
  rig.height_px = options.height;
  rig.ipd_m = options.ipd_m;
  SceneState scene;
  scene.volume.center_in_world = options.volume_center;
  scene.volume.scale = options.volume_scale;
  scene.clip = options.clip_plane;

  StereoFrame frame;  // the eyes: {left, right}
  frame.viewports.reserve(2);
  // With projectors: one viewport per output, a copy of its eye's view.
  StereoFrame outputs;
  if (screens) outputs.viewports.resize(screens->config.outputs.size());
  int64_t warp_ns = 0;
  int warp_frames = 0;
  bool have_frame = false;
  std::optional<AdaptiveSampling> adapt;
  if (options.target_fps > 0)
    adapt.emplace(AdaptiveSampling::Options{.target_fps = options.target_fps});
  int64_t volume_ns = 0, frame_ns = 0;
  const double cpu0 = ProcessCpuSeconds();
  int stale_frames = 0;      // rendered with an old pose (stream lost or quiet)
  std::string last_warning;  // logged when it changes
  const int64_t t0 = MonotonicNowNs();
  int64_t level_t0 = t0, level_ns = 0;
  int level_frames = 0;
  // A still picture (render_app.h): each frame rendered into `held` until
  // the brick store's view is complete, then written.
  const bool still =
      paged != nullptr && options.head && options.complete_timeout_s > 0 && (*sink)->keeps_frames();
  HeldFrameSink held;
  int64_t rendered = 0;  // RenderFrame calls: the frames plus a still picture's waiting ones
  int64_t still_wait_ns = 0;
  int still_timeouts = 0;
  // Renders `view` until complete or --complete-timeout, then writes the last
  // rendering as frame f. *took_ns: its render time (the waits left out).
  auto render_still = [&](const StereoFrame& view, int f, int64_t* took_ns) -> Status {
    const int64_t w0 = MonotonicNowNs();
    const int64_t deadline = w0 + std::llround(options.complete_timeout_s * 1e9);
    StereoFrame again = view;
    *took_ns = 0;
    for (;;) {
      again.index = static_cast<uint64_t>(rendered++);
      const int64_t r0 = MonotonicNowNs();
      CVBAR_RETURN_IF_ERROR((*renderer)->RenderFrame(again, scene, &held));
      *took_ns += MonotonicNowNs() - r0;
      volume_ns += (*renderer)->last_gpu_ns();
      // Complete when this frame was planned and the one before it too: the
      // last rays found every brick they wanted, and this image is theirs.
      const PagedVolumeStats st = paged->stats();
      if (st.complete_since >= 0 && uint64_t(st.complete_since) < again.index) break;
      if (g_stop_signal.load(std::memory_order_relaxed) != 0) break;
      const int64_t now = MonotonicNowNs();
      if (now >= deadline) {
        ++still_timeouts;
        std::fprintf(stderr,
                     "cvbar-render: frame %d: view not complete after --complete-timeout %.1f s "
                     "(%llu visible bricks missing); writing it as it is\n",
                     f, options.complete_timeout_s, (unsigned long long)st.visible_missing);
        break;
      }
      // The next rendering only helps once the cache has decoded more.
      paged->cache().WaitIdle(std::min(0.25, NsToSeconds(deadline - now)));
    }
    still_wait_ns += MonotonicNowNs() - w0 - *took_ns;
    return held.Forward(&tap, static_cast<uint64_t>(f));
  };
  for (int f = 0; f < options.frames; ++f) {
    if (const int signo = g_stop_signal.load(std::memory_order_relaxed); signo != 0) {
      std::fprintf(stderr, "cvbar-render: %s: stopped after %d frames\n", strsignal(signo), f);
      return 128 + signo;
    }
    const int64_t t_display_ns = MonotonicNowNs() + std::llround(options.latency_ms * 1e6);
    Result<ViewerPose> viewer = (*poses)->Sample(static_cast<uint64_t>(f), t_display_ns);
    if (!viewer.ok()) return fail(viewer.status());
    if (viewer->stale) ++stale_frames;
    if (viewer->warning != last_warning) {
      if (!viewer->warning.empty())
        CVBAR_LOG(kWarn, "render", "frame %d: %s", f, viewer->warning.c_str());
      last_warning = viewer->warning;
    }
    if (overlay != nullptr) {
      // Rate over the frames so far (the first frame: not yet known).
      const double elapsed = NsToSeconds(MonotonicNowNs() - t0);
      char rate[48], pose[48], eyes[48];
      std::snprintf(rate, sizeof rate, "%.1f FPS  FRAME %d", f > 0 ? f / elapsed : 0.0, f);
      if (options.head) {
        std::snprintf(pose, sizeof pose, "POSE FIXED (--HEAD)");
      } else {
        std::snprintf(pose, sizeof pose, "POSE %.0f MS %s%s", 1e3 * viewer->pose_age_s,
                      viewer->tracked ? "TRACKED" : "NOT TRACKED", viewer->stale ? " STALE" : "");
      }
      std::snprintf(eyes, sizeof eyes, "EYES %s", viewer->eyes_from_tracker ? "TRACKER" : "IPD");
      char bricks[48] = "";
      if (paged != nullptr && viewer->warning.empty()) {
        // The brick counters where no warning needs the line.
        const PagedVolumeStats st = paged->stats();
        std::snprintf(bricks, sizeof bricks, "REQ %llu RAM %llu GPU %llu MISS %llu UP %.1fMB",
                      (unsigned long long)st.requested, (unsigned long long)st.ram_bricks,
                      (unsigned long long)st.gpu_bricks, (unsigned long long)st.misses_last,
                      1e-6 * double(st.uploaded_bytes_last));
      }
      overlay->SetLines({rate, pose, eyes, bricks[0] ? bricks : viewer->warning});
    }
    // The tool's plane; a frame without the tool keeps the last one.
    if (viewer->tool) scene.clip = ClipPlaneFromTool(*viewer->tool, viewer->head_in_world);
    frame.index = static_cast<uint64_t>(rendered);  // f, unless a still picture waited
    Status s = UpdateStereoFrame(rig, *viewer, &frame);
    if (!s.ok()) {
      if (!have_frame) return fail(s);
      CVBAR_LOG(kWarn, "render", "frame %d: %s; reusing the last eye positions", f,
                s.message().c_str());
    }
    have_frame = true;
    const StereoFrame* submit = &frame;
    if (screens) {
      outputs.index = frame.index;
      outputs.t_pose_ns = frame.t_pose_ns;
      outputs.head_in_world = frame.head_in_world;
      for (size_t i = 0; i < outputs.viewports.size(); ++i) {
        const ScreenOutput& o = screens->config.outputs[i];
        outputs.viewports[i] = frame.viewports[o.eye == Eye::kRight ? 1 : 0];
        outputs.viewports[i].projector = o.projector;
      }
      submit = &outputs;
    }
    int64_t took = 0;
    if (still) {
      if (Status r = render_still(*submit, f, &took); !r.ok()) return fail(r);
    } else {
      const int64_t f0 = MonotonicNowNs();
      if (Status r = (*renderer)->RenderFrame(*submit, scene, &tap); !r.ok()) return fail(r);
      took = MonotonicNowNs() - f0;
      volume_ns += (*renderer)->last_gpu_ns();
      ++rendered;
    }
    frame_ns += took;
    // The first frame pays the driver's shader compilation (lavapipe
    // compiles on first dispatch): left out of the warp average when there are more.
    if (warp != nullptr && (f > 0 || options.frames == 1)) {
      warp_ns += std::max<int64_t>(0, warp->LastFrameNs());
      ++warp_frames;
    }
    if (adapt) {
      // The last level's run: its frames and their wall time (the rate held).
      ++level_frames;
      level_ns += MonotonicNowNs() - level_t0;
      level_t0 = MonotonicNowNs();
      if (adapt->Observe(NsToSeconds(took))) {
        level_frames = 0;
        level_ns = 0;
        const double step = options.dvr.step_voxels * adapt->step();
        CVBAR_LOG(kInfo, "render", "frame %d: %.1f ms, now step %.2f voxels, %d px per ray", f,
                  1e-6 * took, step, adapt->stride());
        if (Status r = (*renderer)->SetStepVoxels(step); !r.ok()) return fail(r);
        if (Status r = (*renderer)->SetPixelStride(adapt->stride()); !r.ok()) return fail(r);
      }
      CVBAR_LOG(kDebug, "render", "frame %d: %.1f ms at step %.2f voxels, %d px per ray", f,
                1e-6 * took, (*renderer)->step_voxels(), (*renderer)->pixel_stride());
    }
  }
  // A signal during the last frame (a still picture's wait) stops the run too.
  if (const int signo = g_stop_signal.load(std::memory_order_relaxed); signo != 0) {
    std::fprintf(stderr, "cvbar-render: %s: stopped after %d frames\n", strsignal(signo),
                 options.frames);
    return 128 + signo;
  }
  const double seconds = NsToSeconds(MonotonicNowNs() - t0);
  const double cpu_seconds = ProcessCpuSeconds() - cpu0;
  const double n = double(rendered);
  char warp_text[64] = "";
  if (warp != nullptr)
    std::snprintf(warp_text, sizeof warp_text, ", warp %.3f ms",
                  1e-6 * double(warp_ns) / std::max(1, warp_frames));
  // volume: submit to fence (the passes and the image-to-buffer copy; the
  // warp's own GPU time is also given apart); readback: the rest of
  // RenderFrame (uniforms, mapping, the sink).
  std::printf(
      "render: %d stereo frames, %.2f stereo frames/s, coverage %.1f%%, volume %.1f ms%s, "
      "readback %.1f ms, cpu %.3f s per stereo frame (%dx%d per eye, device %s)\n",
      int(rendered), n / seconds, 100.0 * tap.coverage(), 1e-6 * volume_ns / n, warp_text,
      1e-6 * (frame_ns - volume_ns) / n, cpu_seconds / n, options.width, options.height,
      (*renderer)->device_name().c_str());
  if (options.method == DvrMethod::kSlices) {
    std::printf("render: method slices, %d slices in the last left view (spacing %.2f voxels)\n",
                (*renderer)->last_slice_count(0), options.dvr.step_voxels);
  }
  if (adapt) {
    // Frames at each step of the adaptive rule, finest first.
    std::string levels;
    for (int l = 0; l < AdaptiveSampling::kLevels; ++l) {
      if (adapt->frames_at_level()[l] == 0) continue;
      char part[64];
      std::snprintf(part, sizeof(part), "%s%d at step %.2f/%dpx", levels.empty() ? "" : ", ",
                    adapt->frames_at_level()[l],
                    options.dvr.step_voxels * AdaptiveSampling::kLevelTable[l].step,
                    AdaptiveSampling::kLevelTable[l].stride);
      levels += part;
    }
    std::printf(
        "render: adaptive sampling to %.1f stereo frames/s: frames at step (voxels)/pixels per "
        "ray: %s; last %.2f/%dpx, held for its last %d frames at %.2f stereo frames/s\n",
        options.target_fps, levels.c_str(), (*renderer)->step_voxels(), (*renderer)->pixel_stride(),
        level_frames, level_ns > 0 ? level_frames / NsToSeconds(level_ns) : 0.0);
  } else {
    std::printf("render: fixed sampling, step %.2f voxels\n", options.dvr.step_voxels);
  }
  if (stale_frames > 0) std::printf("render: %d frames with a stale pose\n", stale_frames);
  if (still) {
    std::string how = "complete";
    if (still_timeouts > 0) how = std::to_string(still_timeouts) + " not complete at the timeout";
    std::printf("render: still frames: %d written after %lld renderings (%s), %.2f s waiting\n",
                options.frames, (long long)rendered, how.c_str(), NsToSeconds(still_wait_ns));
  }
  if (paged != nullptr) {
    for (const Status& s : paged->TakeFailures())
      std::printf("render: %s (its coarser level drawn)\n", s.message().c_str());
    const PagedVolumeStats st = paged->stats();
    rusage u;
    getrusage(RUSAGE_SELF, &u);
    char held[96] = "";
    if (options.hold_after >= 0 && options.hold_after < options.frames) {
      if (st.complete_since >= 0) {
        std::snprintf(held, sizeof held, ", full resolution %lld frames after the head stopped",
                      (long long)std::max<int64_t>(0, st.complete_since - options.hold_after));
      } else {
        std::snprintf(held, sizeof held,
                      ", not at full resolution %d frames after the head stopped",
                      options.frames - 1 - options.hold_after);
      }
    }
    std::printf("render: bricks: %s%s, upload %.0f MB/s, peak RSS %.1f MiB\n", st.Summary().c_str(),
                held, st.upload_mb_per_s, u.ru_maxrss / 1024.0);
  }
  std::printf("render: last head position (%.3f, %.3f, %.3f) m, output %s\n",
              frame.head_in_world.x(), frame.head_in_world.y(), frame.head_in_world.z(),
              options.sink == SinkKind::kNull ? "none (null sink)" : options.out_dir.c_str());
  return 0;
}

}  // namespace cvbar
