#include "client/render/render_app.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "client/pose/pose_client.h"
#include "client/render/output_sink.h"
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
      .Value("object", &o->object, "NAME",
             "tracked object that is the viewer's head (default head)")
      .Value("head", &o->head, "X,Y,Z", "fixed head position in metres; no pose service needed")
      .Value("pose-timeout-ms", &o->pose_timeout_ms, "N",
             "wait for a new pose before reusing the last (default 1000)")
      .Value("volume", &o->volume_path, "PATH",
             "NIfTI-1 .nii/.nii.gz or raw file\n(default " + std::string(kDefaultVolumePath) + ")")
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
      .Value("raw-type", "T", "raw voxel type u8|i16|u16|f32 (default u8)",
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
      .Value("out", &o->out_dir, "DIR", "output directory (default out)")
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
      .Value("canvas", &o->canvas_path, "FILE",
             "canvas file of cvbar-calib canvas: render its usable area and warp\n"
             "into its projectors (2 projectors: p0 left eye, p1 right; else both\n"
             "eyes per projector)")
      .Value("config", &o->config_path, "FILE",
             "screens and projectors (YAML: canvas, outputs with projector, eye,\n"
             "offset, size; see README)")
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
             "transfer function table: lines 'value r g b a' (see README)")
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

// Pose input for the frame loop: a fixed position or the pose stream.
class HeadSource {
 public:
  explicit HeadSource(const RenderAppOptions& o) : options_(o) {}

  Status Open(double* canvas_w, double* canvas_h) {
    if (options_.head) {
      position_ = *options_.head;
      return OkStatus();
    }
    PoseClient::Options po;
    CVBAR_ASSIGN_OR_RETURN(const cli::HostPort endpoint, ParseConnect(options_.connect));
    po.host = endpoint.host;
    po.port = endpoint.port;
    po.client_name = "cvbar-render";
    client_ = std::make_unique<PoseClient>(po);
    if (Status s = client_->Connect(); !s.ok()) {
      return Unavailable("cannot connect to cvbar-trackd: " + s.message());
    }
    const ServerInfo& info = client_->server_info();
    if (info.canvas_width_m > 0 && info.canvas_height_m > 0) {
      *canvas_w = info.canvas_width_m;
      *canvas_h = info.canvas_height_m;
    }
    if (Status s = client_->Subscribe(); !s.ok()) {
      return Unavailable("cannot subscribe to poses at " + options_.connect + ": " + s.message());
    }
    return OkStatus();
  }

  // Updates the head pose from the newest PoseFrame (or keeps the last one).
  Status Next(StereoFrame* frame) {
    if (!client_) return OkStatus();
    Result<PoseFrame> pf = client_->NextFrame(options_.pose_timeout_ms);
    if (!pf.ok()) {
      if (pf.status().code() == StatusCode::kDeadlineExceeded) {
        if (!warned_timeout_) {
          CVBAR_LOG(kWarn, "render", "no PoseFrame within %d ms; reusing the last head pose",
                    options_.pose_timeout_ms);
          warned_timeout_ = true;
        }
        return OkStatus();
      }
      return Unavailable("pose stream from " + options_.connect + ": " + pf.status().message());
    }
    frame->t_pose_ns = pf->t_capture_ns;
    const ObjectPose* o = pf->Find(options_.object);
    if (o == nullptr) {
      if (!warned_missing_) {
        CVBAR_LOG(kWarn, "render", "PoseFrame has no object '%s'; keeping the last head pose",
                  options_.object.c_str());
        warned_missing_ = true;
      }
      return OkStatus();
    }
    position_ = o->world_from_object.translation;
    orientation_ = o->dof >= 6 ? o->world_from_object.rotation : Eigen::Quaterniond::Identity();
    return OkStatus();
  }

  const Eigen::Vector3d& position() const { return position_; }
  const Eigen::Quaterniond& orientation() const { return orientation_; }

 private:
  const RenderAppOptions& options_;
  std::unique_ptr<PoseClient> client_;
  Eigen::Vector3d position_ = kDefaultHead;
  Eigen::Quaterniond orientation_ = Eigen::Quaterniond::Identity();
  bool warned_timeout_ = false;
  bool warned_missing_ = false;
};

}  // namespace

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
  if (pose_timeout_ms < 1) return InvalidArgument("--pose-timeout-ms: must be >= 1");
  if (head && !(head->z() > 0))
    return InvalidArgument("--head: z must be > 0 (in front of the canvas)");
  if (raw) CVBAR_RETURN_IF_ERROR(raw->Check());
  if (!config_path.empty() && !canvas_path.empty())
    return InvalidArgument("--config/--canvas: give one (the config names its canvas file)");
  if ((!config_path.empty() || !canvas_path.empty()) && canvas_width_m > 0)
    return InvalidArgument("--canvas-width/--canvas-height: the canvas file gives the canvas");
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
  HeadSource head(options);
  if (Status s = head.Open(&canvas_w, &canvas_h); !s.ok()) return fail(s);
  Result<std::unique_ptr<PngSink>> sink = PngSink::Create(options.out_dir);
  if (!sink.ok()) return fail(sink.status());
  Result<Volume> volume =
      options.raw ? LoadRawVolume(*options.raw) : LoadVolume(options.volume_path);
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
            options.head ? "--head" : options.connect.c_str());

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
  Result<std::unique_ptr<VolumeRenderer>> renderer =
      VolumeRenderer::Create(ro, std::move(volume).value(), look->tf);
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

  StereoRigOptions rig;
  rig.canvas = screens ? screens->rect.Geometry() : CanvasGeometry::Centered(canvas_w, canvas_h);
  rig.width_px = options.width;
  rig.height_px = options.height;
  rig.ipd_m = options.ipd_m;
  SceneState scene;
  scene.volume.center_in_world = options.volume_center;
  scene.volume.scale = options.volume_scale;

  StereoFrame frame;  // the eyes: {left, right}
  frame.viewports.reserve(2);
  // With projectors: one viewport per output, a copy of its eye's view.
  StereoFrame outputs;
  if (screens) outputs.viewports.resize(screens->config.outputs.size());
  int64_t warp_ns = 0;
  int warp_frames = 0;
  bool have_frame = false;
  const int64_t t0 = MonotonicNowNs();
  for (int f = 0; f < options.frames; ++f) {
    if (Status s = head.Next(&frame); !s.ok()) return fail(s);
    frame.index = static_cast<uint64_t>(f);
    Status s = UpdateStereoFrame(rig, head.position(), head.orientation(), &frame);
    if (!s.ok()) {
      if (!have_frame) return fail(s);
      CVBAR_LOG(kWarn, "render", "frame %d: %s; reusing the last eye positions", f,
                s.message().c_str());
    }
    have_frame = true;
    if (!screens) {
      if (Status r = (*renderer)->RenderFrame(frame, scene, sink->get()); !r.ok()) return fail(r);
      continue;
    }
    outputs.index = frame.index;
    outputs.t_pose_ns = frame.t_pose_ns;
    outputs.head_in_world = frame.head_in_world;
    for (size_t i = 0; i < outputs.viewports.size(); ++i) {
      const ScreenOutput& o = screens->config.outputs[i];
      outputs.viewports[i] = frame.viewports[o.eye == Eye::kRight ? 1 : 0];
      outputs.viewports[i].projector = o.projector;
    }
    if (Status r = (*renderer)->RenderFrame(outputs, scene, sink->get()); !r.ok()) return fail(r);
    // The first frame pays the driver's shader compilation (lavapipe
    // compiles on first dispatch): left out of the average when there are more.
    if (f > 0 || options.frames == 1) {
      warp_ns += std::max<int64_t>(0, warp->LastFrameNs());
      ++warp_frames;
    }
  }
  const double seconds = NsToSeconds(MonotonicNowNs() - t0);
  char warp_text[64] = "";
  if (warp != nullptr)
    std::snprintf(warp_text, sizeof warp_text, "; warp %.3f ms/frame",
                  1e-6 * double(warp_ns) / std::max(1, warp_frames));
  std::printf(
      "render: %d stereo frames in %.2f s = %.2f stereo frames/s (%dx%d per eye, device %s)%s\n",
      options.frames, seconds, options.frames / seconds, options.width, options.height,
      (*renderer)->device_name().c_str(), warp_text);
  if (options.method == DvrMethod::kSlices) {
    std::printf("render: method slices, %d slices in the last left view (spacing %.2f voxels)\n",
                (*renderer)->last_slice_count(0), options.dvr.step_voxels);
  }
  std::printf("render: last head position (%.3f, %.3f, %.3f) m, images in %s/\n",
              frame.head_in_world.x(), frame.head_in_world.y(), frame.head_in_world.z(),
              options.out_dir.c_str());
  return 0;
}

}  // namespace cvbar
