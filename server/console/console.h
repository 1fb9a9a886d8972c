// Console: the operator console the daemon serves in a browser (module
// server/console; README.md there shows the pages). It wires the HTTP and
// WebSocket server (http_server.h) to the daemon's state:
//
//   tracking thread  a sink (server/trackd/console_sink.h) asks FrameDue()
//                    and, at most max(image_rate_hz, state_rate_hz) times a
//                    second, Offer()s a ConsoleFrame: poses, figures, the
//                    triangulated markers and blobs, and, only while someone
//                    looks (ImagesDue()), copies of the camera images and
//                    motion masks. Offer() replaces a frame the worker has not
//                    taken yet (latest wins) and never waits.
//   console worker   draws and JPEG-encodes each distinct watched view at
//                    most image_rate_hz per camera (one encoding shared by all
//                    browsers watching it), builds the state message at most
//                    state_rate_hz, feeds the calibration desk, and hands both
//                    to the server, whose per-browser queues drop stale frames.
//   io thread        answers the routes (console_api.cc): info, snapshots,
//                    teach (through the PoseService, i.e. the daemon's teach
//                    path), parameters, epipolar lines, calibration.
//
// Nothing here touches the tracker: everything comes through ConsoleFrame
// and the PoseService, so the tracking thread never waits for a browser.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/console/camera_views.h"
#include "server/console/http_server.h"
#include "server/net/pose_service.h"
#include "server/vision/camera.h"
#include "server/vision/rigid_body.h"
#include "server/vision/tracker.h"

namespace cvbar {

class CalibDesk;
class CanvasDesk;

struct ConsoleOptions {
  std::string bind = "127.0.0.1";
  int port = 7780;   // 0: any free port
  std::string root;  // the pages; empty: ConsoleStaticDir()
  double image_rate_hz = 15.0;
  double state_rate_hz = 20.0;
  int jpeg_quality = 80;
  int max_connections = 32;
  std::optional<TokenTable> tokens;  // the pose service's; none: loopback only, all control
  // Where the calibration desks write what an operator accepts.
  std::string calibration_dir = ".";
  // Stores a V4L2 control set live (POST /api/camera/control) into the
  // daemon's config file; empty: set live only (no config file).
  std::function<Status(int camera, const std::string& name, int64_t value)> save_control;
};

// What the console knows of the daemon from the start.
struct ConsoleSetup {
  std::string name;
  std::string source;  // Describe() of the frame source
  bool synthetic = false;
  Rig rig;
  double canvas_width_m = 0.0, canvas_height_m = 0.0;
  std::vector<std::string> devices;  // the V4L2 devices of the rig, by camera (else empty)
};

// Synthetic sources only: where the head really was (reconstruction checks).
struct ConsoleTruth {
  Rigid3d world_from_head;
  Eigen::Vector3d left_eye = Eigen::Vector3d::Zero(), right_eye = Eigen::Vector3d::Zero();
};

// One frame set, as the console is shown it.
struct ConsoleFrame {
  uint64_t seq = 0;
  int64_t t_capture_ns = 0;
  bool images = false;                   // cameras[i].image filled
  std::vector<CameraSample> cameras;     // one per rig camera (blobs always)
  std::vector<MarkerCandidate> markers;  // triangulated, world
  std::vector<MarkerColour> colours;     // the tracker's colour classes
  std::vector<MarkerSpec> marker_specs;  // the markers (name -> colour)
  PoseFrame poses;
  TrackerStats stats;
  std::optional<ConsoleTruth> truth;
};

// build/console (the build tree, beside build/bin) or PREFIX/share/cvbar/console.
std::string ConsoleStaticDir();

class Console final : public WsHandler {
 public:
  static Result<std::unique_ptr<Console>> Create(ConsoleOptions options, ConsoleSetup setup,
                                                 PoseService* service);
  ~Console() override;

  Status Start();  // the server and the worker
  void Stop();     // idempotent
  int port() const { return server_->port(); }

  // Tracking thread; both are a few atomic loads.
  bool FrameDue(int64_t now_ns) const;
  bool ImagesDue(int64_t now_ns) const;
  void Offer(std::shared_ptr<ConsoleFrame> frame);

  // WsHandler (io thread).
  void OnOpen(uint64_t client, Role role) override;
  void OnMessage(uint64_t client, const std::string& text) override;
  void OnClose(uint64_t client) override;

 private:
  Console(ConsoleOptions options, ConsoleSetup setup, PoseService* service);
  void RegisterRoutes();      // console_api.cc
  void RegisterDeskRoutes();  // console_desks.cc: camera and canvas calibration
  // console_cameras.cc: V4L2 controls and the device preview.
  void RegisterCameraRoutes();
  // Runs slow work (writing a 40 MB canvas file) off the io thread; joined by Stop().
  void Background(std::function<void()> job);
  void WorkerLoop();
  void SendImages(const ConsoleFrame& frame, int64_t now_ns);
  void SendState(const ConsoleFrame& frame, int64_t now_ns);
  std::string StateJson(const ConsoleFrame& frame);  // console_state.cc
  std::string InfoJson(Role role);                   // console_state.cc
  std::shared_ptr<const ConsoleFrame> LatestImages() const;
  void CountWatchers();  // under state_mu_: watchers_, image_watchers_ from watchers_by_id_
  void Interest() { last_interest_ns_.store(NowNs(), std::memory_order_relaxed); }
  static int64_t NowNs();

  ConsoleOptions options_;
  ConsoleSetup setup_;
  PoseService* service_;
  std::unique_ptr<ConsoleServer> server_;
  std::unique_ptr<CalibDesk> calib_;
  std::unique_ptr<CanvasDesk> canvas_;
  std::atomic<int> calib_camera_{-1};  // the camera the calibration desk collects from
  std::mutex jobs_mu_;
  struct Job {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::vector<Job> jobs_;  // Background's, joined when done (or by Stop)

  // Tracking thread -> worker: the newest frame not yet taken.
  std::mutex mu_;
  std::condition_variable cv_;
  std::shared_ptr<ConsoleFrame> pending_;
  bool stopping_ = false;
  std::thread worker_;
  std::atomic<int64_t> next_frame_ns_{0};
  std::atomic<int64_t> last_interest_ns_{0};  // an HTTP request or a watcher
  std::atomic<int> watchers_{0};              // WebSocket clients
  std::atomic<int> image_watchers_{0};        // of them, those watching a camera view

  // Worker and io thread.
  mutable std::mutex state_mu_;
  std::shared_ptr<const ConsoleFrame> latest_;                // newest frame
  std::shared_ptr<const ConsoleFrame> latest_images_;         // newest frame with images
  std::map<uint64_t, std::vector<ViewSpec>> watchers_by_id_;  // each client's watched views
  // Worker only.
  std::map<std::string, int64_t> next_image_ns_;  // per view key
  int64_t next_state_ns_ = 0;
  double images_per_s_ = 0, bytes_per_s_ = 0;
  int64_t rate_window_ns_ = 0;
  uint64_t rate_images_ = 0, rate_bytes_ = 0;
};

}  // namespace cvbar
