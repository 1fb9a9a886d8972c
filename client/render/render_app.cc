#include "client/render/render_app.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <sstream>

#include "client/pose/pose_client.h"
#include "client/render/output_sink.h"
#include "client/render/volume_renderer.h"
#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

constexpr double kDefaultCanvasWidthM = 0.4;
constexpr double kDefaultCanvasHeightM = 0.3;
// Where the head is assumed until the tracker reports it.
const Eigen::Vector3d kDefaultHead(0.0, 0.0, 0.6);

Result<double> ParseDouble(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(v)) {
    return InvalidArgument(flag + ": '" + text + "' is not a number");
  }
  return v;
}

Result<int> ParseInt(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || v < -(1L << 30) || v > (1L << 30)) {
    return InvalidArgument(flag + ": '" + text + "' is not an integer");
  }
  return static_cast<int>(v);
}

Result<Eigen::Vector3d> ParseVec3(const std::string& flag, const std::string& text) {
  Eigen::Vector3d v;
  std::stringstream ss(text);
  std::string part;
  int n = 0;
  while (std::getline(ss, part, ',')) {
    if (n >= 3) break;
    Result<double> x = ParseDouble(flag, part);
    if (!x.ok()) return InvalidArgument(flag + ": '" + text + "' is not X,Y,Z");
    v[n++] = *x;
  }
  if (n != 3 || ss.rdbuf()->in_avail() > 0)
    return InvalidArgument(flag + ": '" + text + "' is not X,Y,Z");
  return v;
}

Status SplitHostPort(const std::string& text, std::string* host, int* port) {
  const size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    return InvalidArgument("--connect: '" + text + "' is not HOST:PORT");
  }
  *host = text.substr(0, colon);
  Result<int> p = ParseInt("--connect", text.substr(colon + 1));
  if (!p.ok() || *p < 1 || *p > 65535) {
    return InvalidArgument("--connect: '" + text + "': port must be in [1, 65535]");
  }
  *port = *p;
  return OkStatus();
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
    CVBAR_RETURN_IF_ERROR(SplitHostPort(options_.connect, &po.host, &po.port));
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
  std::string host;
  int port = 0;
  CVBAR_RETURN_IF_ERROR(SplitHostPort(connect, &host, &port));
  return dvr.Check();
}

std::string RenderAppUsage() {
  return "usage: cvbar-render [options]\n"
         "Headless Vulkan stereo volume renderer: one PNG per eye per frame.\n"
         "  --connect HOST:PORT   pose service of cvbar-trackd (default 127.0.0.1:7700)\n"
         "  --object NAME         tracked object that is the viewer's head (default head)\n"
         "  --head X,Y,Z          fixed head position in metres; no pose service needed\n"
         "  --pose-timeout-ms N   wait for a new pose before reusing the last (default 1000)\n"
         "  --volume PATH         NIfTI-1 .nii/.nii.gz or raw file\n"
         "                        (default /usr/share/mricron/templates/ch2.nii.gz)\n"
         "  --raw-dims X,Y,Z      read --volume as raw voxels of these dims\n"
         "  --raw-type T          raw voxel type u8|i16|u16|f32 (default u8)\n"
         "  --raw-spacing-mm X,Y,Z  raw voxel size in mm (default 1,1,1)\n"
         "  --raw-big-endian      raw voxels are big-endian\n"
         "  --volume-scale S      scale of the volume box (default 1 = real size)\n"
         "  --volume-center X,Y,Z centre of the volume box in metres (default 0,0,0:\n"
         "                        half in front of, half behind the canvas)\n"
         "  --frames N            stereo frames to render (default 1)\n"
         "  --out DIR             output directory (default out)\n"
         "  --width W             pixels per eye (default 640)\n"
         "  --height H            pixels per eye (default 480)\n"
         "  --canvas-width M      canvas width in metres (default: from the server, else 0.4)\n"
         "  --canvas-height M     canvas height in metres (default: from the server, else 0.3)\n"
         "  --ipd M               interpupillary distance in metres (default 0.064)\n"
         "  --step V              ray step in voxels (default 1)\n"
         "  --no-skip             disable empty-space skipping\n"
         "  --shading             gradient headlight shading (slower)\n"
         "  --log-level SPEC      error|warn|info|debug, per module: info,render=debug\n"
         "  --help                this text\n";
}

Result<RenderAppOptions> ParseRenderAppArgs(int argc, const char* const* argv) {
  RenderAppOptions o;
  RawVolumeSpec raw;
  bool have_raw = false;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    auto value = [&]() -> Result<std::string> {
      if (i + 1 >= argc) return InvalidArgument(flag + ": needs a value");
      return std::string(argv[++i]);
    };
    if (flag == "--help" || flag == "-h") {
      o.help = true;
    } else if (flag == "--no-skip") {
      o.dvr.empty_space_skipping = false;
    } else if (flag == "--shading") {
      o.dvr.shading = true;
    } else if (flag == "--raw-big-endian") {
      raw.big_endian = true;
    } else {
      static const char* const kValueFlags[] = {
          "--connect",      "--object",        "--head",         "--pose-timeout-ms",
          "--volume",       "--raw-dims",      "--raw-type",     "--raw-spacing-mm",
          "--volume-scale", "--volume-center", "--frames",       "--out",
          "--width",        "--height",        "--canvas-width", "--canvas-height",
          "--ipd",          "--step",          "--log-level"};
      if (std::find(std::begin(kValueFlags), std::end(kValueFlags), flag) ==
          std::end(kValueFlags)) {
        return InvalidArgument(flag + ": unknown option (see --help)");
      }
      CVBAR_ASSIGN_OR_RETURN(std::string v, value());
      if (flag == "--connect") {
        o.connect = v;
      } else if (flag == "--object") {
        o.object = v;
      } else if (flag == "--head") {
        CVBAR_ASSIGN_OR_RETURN(o.head, ParseVec3(flag, v));
      } else if (flag == "--pose-timeout-ms") {
        CVBAR_ASSIGN_OR_RETURN(o.pose_timeout_ms, ParseInt(flag, v));
      } else if (flag == "--volume") {
        o.volume_path = v;
      } else if (flag == "--raw-dims") {
        CVBAR_ASSIGN_OR_RETURN(Eigen::Vector3d d, ParseVec3(flag, v));
        for (int a = 0; a < 3; ++a) raw.dims[a] = static_cast<int>(d[a]);
        have_raw = true;
      } else if (flag == "--raw-type") {
        CVBAR_ASSIGN_OR_RETURN(raw.type, ParseVoxelType(v));
      } else if (flag == "--raw-spacing-mm") {
        CVBAR_ASSIGN_OR_RETURN(Eigen::Vector3d s, ParseVec3(flag, v));
        raw.spacing_m = s * 1e-3;
      } else if (flag == "--volume-scale") {
        CVBAR_ASSIGN_OR_RETURN(o.volume_scale, ParseDouble(flag, v));
      } else if (flag == "--volume-center") {
        CVBAR_ASSIGN_OR_RETURN(o.volume_center, ParseVec3(flag, v));
      } else if (flag == "--frames") {
        CVBAR_ASSIGN_OR_RETURN(o.frames, ParseInt(flag, v));
      } else if (flag == "--out") {
        o.out_dir = v;
      } else if (flag == "--width") {
        CVBAR_ASSIGN_OR_RETURN(o.width, ParseInt(flag, v));
      } else if (flag == "--height") {
        CVBAR_ASSIGN_OR_RETURN(o.height, ParseInt(flag, v));
      } else if (flag == "--canvas-width") {
        CVBAR_ASSIGN_OR_RETURN(o.canvas_width_m, ParseDouble(flag, v));
        if (o.canvas_width_m <= 0) return InvalidArgument("--canvas-width: must be > 0");
      } else if (flag == "--canvas-height") {
        CVBAR_ASSIGN_OR_RETURN(o.canvas_height_m, ParseDouble(flag, v));
        if (o.canvas_height_m <= 0) return InvalidArgument("--canvas-height: must be > 0");
      } else if (flag == "--ipd") {
        CVBAR_ASSIGN_OR_RETURN(o.ipd_m, ParseDouble(flag, v));
      } else if (flag == "--step") {
        CVBAR_ASSIGN_OR_RETURN(o.dvr.step_voxels, ParseDouble(flag, v));
      } else if (flag == "--log-level") {
        if (!SetLogSpec(v)) return InvalidArgument("--log-level: unknown level in '" + v + "'");
      }
    }
  }
  if (have_raw) {
    raw.path = o.volume_path;
    o.raw = raw;
  }
  if (!o.help) CVBAR_RETURN_IF_ERROR(o.Check());
  return o;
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
  CVBAR_LOG(kInfo, "render", "canvas %.3f x %.3f m, head from %s", canvas_w, canvas_h,
            options.head ? "--head" : options.connect.c_str());

  RendererOptions ro;
  ro.viewports = 2;
  ro.width_px = options.width;
  ro.height_px = options.height;
  ro.dvr = options.dvr;
  Result<std::unique_ptr<VolumeRenderer>> renderer =
      VolumeRenderer::Create(ro, std::move(volume).value(), TransferFunction::MriHead());
  if (!renderer.ok()) return fail(renderer.status());

  StereoRigOptions rig;
  rig.canvas = CanvasGeometry::Centered(canvas_w, canvas_h);
  rig.width_px = options.width;
  rig.height_px = options.height;
  rig.ipd_m = options.ipd_m;
  SceneState scene;
  scene.volume.center_in_world = options.volume_center;
  scene.volume.scale = options.volume_scale;

  StereoFrame frame;
  frame.viewports.reserve(2);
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
    if (Status r = (*renderer)->RenderFrame(frame, scene, sink->get()); !r.ok()) return fail(r);
  }
  const double seconds = NsToSeconds(MonotonicNowNs() - t0);
  std::printf(
      "render: %d stereo frames in %.2f s = %.2f stereo frames/s (%dx%d per eye, device %s)\n",
      options.frames, seconds, options.frames / seconds, options.width, options.height,
      (*renderer)->device_name().c_str());
  std::printf("render: last head position (%.3f, %.3f, %.3f) m, images in %s/\n",
              frame.head_in_world.x(), frame.head_in_world.y(), frame.head_in_world.z(),
              options.out_dir.c_str());
  return 0;
}

}  // namespace cvbar
