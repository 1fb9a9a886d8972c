// cvbar-render's composition root (render_app_compose.h): the pose input
// (--head, --head-path orbit, --poses, --connect), the sink, the volume or
// brick store, the renderer and its stages, and the frame loop's options.
#include "client/render/render_app_compose.h"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <optional>
#include <utility>

#include "client/brick/brick_levels.h"
#include "client/brick/brick_store.h"
#include "client/pose/pose_client.h"
#include "client/render/overlay_stage.h"
#include "client/render/paged_volume_source.h"
#include "client/render/screen_config.h"
#include "client/render/warp_stage.h"
#include "client/view/head_path.h"
#include "client/volume/dicom_reader.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

constexpr double kDefaultCanvasWidthM = 0.4;
constexpr double kDefaultCanvasHeightM = 0.3;
// Where the head is assumed until the tracker reports it.
const Eigen::Vector3d kDefaultHead(0.0, 0.0, 0.6);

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

// The pose client options of --connect and --token-file.
Result<PoseClient::Options> DaemonClientOptions(const RenderAppOptions& o) {
  PoseClient::Options po;
  CVBAR_ASSIGN_OR_RETURN(const cli::HostPort endpoint, ParseConnect(o.connect));
  po.host = endpoint.host;
  po.port = endpoint.port;
  po.client_name = "cvbar-render";
  CVBAR_ASSIGN_OR_RETURN(po.token, ReadClientToken(o.token_file));
  return po;
}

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
  pi.light = o.light_object;
  if (!o.poses_path.empty()) {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<ReplayPoseInput> replay,
                           ReplayPoseInput::Load(o.poses_path, pi));
    return std::unique_ptr<PoseInput>(std::move(replay));
  }
  CVBAR_ASSIGN_OR_RETURN(const PoseClient::Options po, DaemonClientOptions(o));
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

}  // namespace

Eigen::Vector3d OrbitHeadPosition(int frame) { return OrbitHeadAtFrame(frame); }

Result<RenderRun> ComposeRenderRun(const RenderAppOptions& options) {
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
    CVBAR_ASSIGN_OR_RETURN(screens, load());
  }

  // Cheap checks first: a missing daemon or an unwritable output directory is
  // reported before the volume is read and the device is set up.
  double canvas_w = kDefaultCanvasWidthM, canvas_h = kDefaultCanvasHeightM;
  RenderRun run;
  CVBAR_ASSIGN_OR_RETURN(run.poses, OpenPoseInput(options, &canvas_w, &canvas_h));
  // A raw-frame reader that goes away must end the run with a one-line
  // error (EPIPE from the write), not kill the process with SIGPIPE.
  if (options.sink == SinkKind::kRaw) std::signal(SIGPIPE, SIG_IGN);
  DisplaySink* display = nullptr;  // owned by run.sink
  if (options.sink == SinkKind::kDisplay) {
    CVBAR_ASSIGN_OR_RETURN(
        std::unique_ptr<DisplaySink> d,
        OpenDisplaySinkFor(options, screens ? screens->config.outputs : std::vector<ScreenOutput>{},
                           screens ? screens->maps : std::vector<WarpMap>{}));
    display = d.get();
    run.sink = std::move(d);
  } else {
    CVBAR_ASSIGN_OR_RETURN(run.sink, CreateSink(options.sink, options.out_dir));
  }
  if (!options.timing_path.empty()) {
    CVBAR_ASSIGN_OR_RETURN(run.timing, TimingCsv::Open(options.timing_path));
  }
  // A brick store: opened (mmap), its finest level of at most 64 M voxels read
  // for the look, then dropped (the RAM budget is the cache's).
  std::shared_ptr<const BrickStore> store;
  if (!options.raw && IsBrickStorePath(options.volume_path)) {
    CVBAR_ASSIGN_OR_RETURN(store, BrickStore::Open(options.volume_path));
  }
  Result<Volume> volume = store         ? ReadLookLevel(*store)
                          : options.raw ? LoadRawVolume(*options.raw)
                          : IsDicomPath(options.volume_path)
                              ? LoadDicom(options.volume_path, {.series = options.series})
                              : LoadVolume(options.volume_path);
  CVBAR_RETURN_IF_ERROR(volume.status());
  if (options.canvas_width_m > 0) {
    canvas_w = options.canvas_width_m;
    canvas_h = options.canvas_height_m;
  }
  if (screens) {
    canvas_w = screens->rect.x1 - screens->rect.x0;
    canvas_h = screens->rect.y1 - screens->rect.y0;
  }
  CVBAR_LOG(kInfo, "render", "canvas %.3f x %.3f m, head from %s", canvas_w, canvas_h,
            run.poses->Describe().c_str());

  RendererOptions ro;
  ro.viewports = screens ? static_cast<int>(screens->config.outputs.size()) : 2;
  ro.width_px = options.width;
  ro.height_px = options.height;
  ro.dvr = options.dvr;
  ro.dvr.refine = options.refine && options.method == DvrMethod::kRaymarch &&
                  (options.target_fps > 0 || options.ray_stride > 1);
  ro.dvr.point_light = options.light || !options.light_object.empty();
  ro.device = options.device;
  ro.method = options.method;
  if (display != nullptr) {
    ro.instance_extensions = display->InstanceExtensions();
    ro.make_surfaces = [display](VkInstance instance, VkPhysicalDevice physical) {
      return display->CreateSurfaces(instance, physical);
    };
  }
  CVBAR_ASSIGN_OR_RETURN(const Look look, ChooseLook(*volume, options.look));
  std::printf("render: %s\n", look.Describe().c_str());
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
        look.tf);
  } else {
    renderer = VolumeRenderer::Create(ro, std::move(volume).value(), look.tf);
  }
  CVBAR_ASSIGN_OR_RETURN(run.renderer, std::move(renderer));
  VolumeRenderer& r = *run.renderer;
  if (options.ray_stride > 1) CVBAR_RETURN_IF_ERROR(r.SetPixelStride(options.ray_stride));
  WarpStage* warp = nullptr;  // owned by the renderer
  if (screens) {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<WarpStage> stage,
                           WarpStage::Create(r.device(), screens->maps, screens->rect));
    warp = stage.get();
    CVBAR_RETURN_IF_ERROR(r.AppendStage(std::move(stage)));
    for (size_t i = 0; i < screens->config.outputs.size(); ++i) {
      const ScreenOutput& o = screens->config.outputs[i];
      CVBAR_LOG(kInfo, "render", "output %zu: projector %d, %s eye, %dx%d at +%d+%d", i,
                o.projector, EyeName(o.eye), screens->maps[i].width_px, screens->maps[i].height_px,
                o.offset_x_px, o.offset_y_px);
    }
  }

  const CanvasGeometry canvas =
      screens ? screens->rect.Geometry() : CanvasGeometry::Centered(canvas_w, canvas_h);
  if (display != nullptr && !screens) {
    // A window per eye: the warp shows the eye image 1:1 in it (and
    // carries the late correction).
    const CanvasRect rect{canvas.lower_left.x(), canvas.lower_left.y(), canvas.lower_right.x(),
                          canvas.upper_left.y()};
    std::vector<WarpMap> maps;
    for (int v = 0; v < 2; ++v) {
      const WindowPlacement& p = display->window(v).placement();
      maps.push_back(IdentityWarpMap(rect, p.width, p.height));
    }
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<WarpStage> stage,
                           WarpStage::Create(r.device(), std::move(maps), rect));
    warp = stage.get();
    CVBAR_RETURN_IF_ERROR(r.AppendStage(std::move(stage)));
  }

  OverlayStage* overlay = nullptr;  // owned by the renderer; the last stage
  if (options.overlay) {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<OverlayStage> stage, OverlayStage::Create(r.device()));
    overlay = stage.get();
    CVBAR_RETURN_IF_ERROR(r.AppendStage(std::move(stage)));
  }

  if (display != nullptr) {
    CVBAR_RETURN_IF_ERROR(display->Attach(r.device()));
    CVBAR_RETURN_IF_ERROR(r.SetPresenter(display));
  }

  if (options.frame_lock_hz > 0) {
    FrameLock::Options lo;
    CVBAR_ASSIGN_OR_RETURN(lo.rate, FrameRateFromHz(options.frame_lock_hz));
    lo.group = options.barrier_group;
    lo.members = options.barrier_members > 0 ? uint32_t(options.barrier_members) : 1;
    lo.pace = false;  // the frame loop sleeps until each frame's start
    CVBAR_ASSIGN_OR_RETURN(PoseClient::Options po, DaemonClientOptions(options));
    po.client_name = "cvbar-render frame lock";
    CVBAR_ASSIGN_OR_RETURN(run.lock, FrameLock::Create(po, lo));
  }

  FrameLoopParts& parts = run.parts;
  parts.display = display;
  parts.lock = run.lock.get();
  parts.renderer = run.renderer.get();
  parts.poses = run.poses.get();
  parts.sink = run.sink.get();
  parts.paged = paged;
  parts.warp = warp;
  parts.overlay = overlay;
  if (screens) parts.outputs = screens->config.outputs;
  parts.rig.canvas = canvas;
  parts.rig.width_px = options.width;
  parts.rig.height_px = options.height;
  parts.rig.ipd_m = options.ipd_m;
  parts.scene.volume.center_in_world = options.volume_center;
  parts.scene.volume.scale = options.volume_scale;
  parts.scene.clip = options.clip_plane;
  if (options.light) parts.scene.light = PointLight{*options.light};
  FrameLoopOptions& loop = run.loop;
  loop.frames = options.frames;
  loop.latency_ms = options.latency_ms;
  loop.fixed_head = options.head.has_value();
  loop.target_fps = options.target_fps;
  loop.base_step_voxels = options.dvr.step_voxels;
  loop.complete_timeout_s = options.complete_timeout_s;
  loop.late_latch = options.late_latch;
  loop.refresh_hz = options.refresh_hz;
  if (run.timing)
    loop.on_frame_times = [timing = run.timing.get()](const FrameTimes& t) { timing->Add(t); };
  CVBAR_ASSIGN_OR_RETURN(const LateCorrectionChoice late,
                         ParseLateCorrection(options.late_correction));
  if (warp != nullptr)
    loop.late_correction_depth_m =
        LateCorrectionDepth(late, r.volume_info(), parts.scene.volume, canvas, options.dvr.mode);
  loop.on_still_timeout = [timeout_s = options.complete_timeout_s](int f,
                                                                   const PagedVolumeStats& st) {
    std::fprintf(stderr,
                 "cvbar-render: frame %d: view not complete after --complete-timeout %.1f s "
                 "(%llu visible bricks missing); writing it as it is\n",
                 f, timeout_s, (unsigned long long)st.visible_missing);
  };
  RunReport& report = run.report;
  report.width_px = options.width;
  report.height_px = options.height;
  report.device_name = r.device_name();
  report.step_voxels = options.dvr.step_voxels;
  report.target_fps = options.target_fps;
  report.slices = options.method == DvrMethod::kSlices;
  report.frames = options.frames;
  report.hold_after = options.hold_after;
  report.output = options.sink == SinkKind::kNull ? "none (null sink)" : options.out_dir;
  if (display != nullptr)
    report.output = std::to_string(display->options().outputs.size()) + " " +
                    DisplayBackendName(display->options().backend) + " windows (" +
                    PresentModeName(display->options().outputs[0].mode) + ")";
  return run;
}

}  // namespace cvbar
