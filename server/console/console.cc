// The console's life cycle, its worker thread (camera views and the state
// message) and its WebSocket watchers (console.h).
#include "server/console/console.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "server/base/clock.h"
#include "server/base/json.h"
#include "server/base/log.h"
#include "server/console/calib_desk.h"
#include "server/console/canvas_desk.h"
#include "server/console/json_reader.h"

namespace cvbar {

namespace {

constexpr int64_t kInterestNs = 5'000'000'000;  // an HTTP request keeps images sampled 5 s
constexpr size_t kMaxViewsPerWatcher = 16;

int64_t PeriodNs(double hz) { return static_cast<int64_t>(1e9 / hz); }

// The next time a rate-limited thing is due: one period after the last due
// time, not after now, so frames that come a little late do not lower the
// rate (frames at 60 Hz give 15 images/s, not 12); after a pause, from now.
int64_t NextDue(int64_t due, int64_t now, int64_t period) {
  due += period;
  return due < now - period ? now : due;
}

// The binary image message: uint32 little-endian header length, the JSON
// header, the JPEG.
std::shared_ptr<const std::string> ImageMessage(const std::string& header,
                                                const std::string& jpeg) {
  auto m = std::make_shared<std::string>();
  const uint32_t n = static_cast<uint32_t>(header.size());
  m->reserve(4 + header.size() + jpeg.size());
  for (int k = 0; k < 4; ++k) m->push_back(static_cast<char>((n >> (8 * k)) & 0xFF));
  m->append(header);
  m->append(jpeg);
  return m;
}

}  // namespace

std::string ConsoleStaticDir() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return "console";
  const std::filesystem::path prefix = exe.parent_path().parent_path();
  // The build tree (build/bin -> build/console), else the install tree
  // (PREFIX/bin -> PREFIX/share/cvbar/console).
  const std::filesystem::path build_dir = prefix / "console";
  if (std::filesystem::is_directory(build_dir, ec)) return build_dir.string();
  return (prefix / "share" / "cvbar" / "console").string();
}

int64_t Console::NowNs() { return MonotonicNowNs(); }

Console::Console(ConsoleOptions options, ConsoleSetup setup, PoseService* service)
    : options_(std::move(options)), setup_(std::move(setup)), service_(service) {}

Result<std::unique_ptr<Console>> Console::Create(ConsoleOptions options, ConsoleSetup setup,
                                                 PoseService* service) {
  if (options.root.empty()) options.root = ConsoleStaticDir();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(std::filesystem::path(options.root) / "index.html", ec))
    return NotFound("console.root: " + options.root +
                    ": no index.html (the console's pages; built into build/console, installed "
                    "into share/cvbar/console)");
  std::unique_ptr<Console> c(new Console(std::move(options), std::move(setup), service));
  ConsoleServerOptions so;
  so.bind = c->options_.bind;
  so.port = c->options_.port;
  so.static_root = c->options_.root;
  so.tokens = c->options_.tokens;
  so.max_connections = c->options_.max_connections;
  CalibDeskOptions calib;
  for (const CameraModel& cam : c->setup_.rig.cameras) calib.cameras.push_back(cam.name);
  calib.rig_path = c->options_.calibration_dir + "/{camera}.yml";
  c->calib_ = std::make_unique<CalibDesk>(calib);
  CanvasDeskOptions canvas;
  canvas.output_path = c->options_.calibration_dir + "/canvas.yml";
  c->canvas_ = std::make_unique<CanvasDesk>(canvas);
  c->server_ = std::make_unique<ConsoleServer>(so);
  c->server_->SetWsHandler(c.get());
  c->RegisterRoutes();
  c->RegisterDeskRoutes();
  c->RegisterCameraRoutes();
  return c;
}

Console::~Console() { Stop(); }

Status Console::Start() {
  CVBAR_RETURN_IF_ERROR(server_->Start());
  worker_ = std::thread([this] { WorkerLoop(); });
  return OkStatus();
}

void Console::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return;
    stopping_ = true;
  }
  cv_.notify_all();
  if (server_) server_->Stop();
  if (worker_.joinable()) worker_.join();
  std::vector<Job> jobs;
  {
    std::lock_guard<std::mutex> lock(jobs_mu_);
    jobs.swap(jobs_);
  }
  for (Job& j : jobs) j.thread.join();
  if (calib_) calib_->Stop();
  if (canvas_) canvas_->Stop();
}

void Console::Background(std::function<void()> job) {
  std::lock_guard<std::mutex> lock(jobs_mu_);
  // Join the jobs that have finished, so that threads do not pile up.
  for (auto it = jobs_.begin(); it != jobs_.end();) {
    if (it->done->load()) {
      it->thread.join();
      it = jobs_.erase(it);
    } else {
      ++it;
    }
  }
  auto done = std::make_shared<std::atomic<bool>>(false);
  jobs_.push_back(Job{std::thread([job = std::move(job), done] {
                        job();
                        done->store(true);
                      }),
                      done});
}

bool Console::FrameDue(int64_t now_ns) const {
  return now_ns >= next_frame_ns_.load(std::memory_order_relaxed);
}

bool Console::ImagesDue(int64_t now_ns) const {
  // Images only for a browser that watches a camera view (a page of plots
  // alone needs none), a calibration collecting, or a recent HTTP request.
  return image_watchers_.load(std::memory_order_relaxed) > 0 ||
         calib_camera_.load(std::memory_order_relaxed) >= 0 ||
         now_ns - last_interest_ns_.load(std::memory_order_relaxed) < kInterestNs;
}

void Console::Offer(std::shared_ptr<ConsoleFrame> frame) {
  const int64_t now = NowNs();
  const double hz = std::max(options_.image_rate_hz, options_.state_rate_hz);
  next_frame_ns_.store(NextDue(next_frame_ns_.load(std::memory_order_relaxed), now, PeriodNs(hz)),
                       std::memory_order_relaxed);
  {
    std::lock_guard<std::mutex> lock(mu_);
    pending_ = std::move(frame);  // a frame the worker has not taken is replaced
  }
  cv_.notify_one();
}

void Console::OnOpen(uint64_t client, Role role) {
  std::lock_guard<std::mutex> lock(state_mu_);
  watchers_by_id_[client];
  CountWatchers();
}

void Console::CountWatchers() {
  int with_views = 0;
  for (const auto& [id, views] : watchers_by_id_) with_views += !views.empty();
  watchers_.store(static_cast<int>(watchers_by_id_.size()), std::memory_order_relaxed);
  image_watchers_.store(with_views, std::memory_order_relaxed);
}

void Console::OnClose(uint64_t client) {
  std::lock_guard<std::mutex> lock(state_mu_);
  watchers_by_id_.erase(client);
  CountWatchers();
}

void Console::OnMessage(uint64_t client, const std::string& text) {
  auto error = [&](const std::string& message) {
    JsonWriter w;
    w.BeginObject().Key("type").String("error").Key("error").String(message).EndObject();
    server_->Send(client, WsMessage{false, std::make_shared<const std::string>(w.str()), ""});
  };
  Result<JsonValue> msg = ParseJson(text);
  if (!msg.ok()) return error(msg.status().message());
  Result<std::string> type = msg->GetString("type", 32);
  if (!type.ok()) return error(type.status().message());
  if (*type != "watch") return error("type: must be 'watch', not '" + *type + "'");
  const JsonValue* views = msg->Find("views");
  if (views == nullptr || !views->is_array()) return error("views: must be a list");
  if (views->items().size() > kMaxViewsPerWatcher)
    return error("views: at most " + std::to_string(kMaxViewsPerWatcher));
  std::vector<MarkerColour> colours;
  {
    std::lock_guard<std::mutex> lock(state_mu_);
    if (latest_) colours = latest_->colours;
  }
  std::vector<ViewSpec> specs;
  for (size_t i = 0; i < views->items().size(); ++i) {
    Result<ViewSpec> spec = ParseViewSpec(views->items()[i], "views[" + std::to_string(i) + "]",
                                          colours, static_cast<int>(setup_.rig.cameras.size()));
    if (!spec.ok()) return error(spec.status().message());
    specs.push_back(*spec);
  }
  std::lock_guard<std::mutex> lock(state_mu_);
  auto it = watchers_by_id_.find(client);
  if (it == watchers_by_id_.end()) return;
  it->second = std::move(specs);
  CountWatchers();
}

std::shared_ptr<const ConsoleFrame> Console::LatestImages() const {
  std::lock_guard<std::mutex> lock(state_mu_);
  return latest_images_;
}

void Console::WorkerLoop() {
  while (true) {
    std::shared_ptr<ConsoleFrame> frame;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return stopping_ || pending_ != nullptr; });
      if (stopping_) return;
      frame = std::move(pending_);
    }
    {
      std::lock_guard<std::mutex> lock(state_mu_);
      latest_ = frame;
      if (frame->images) latest_images_ = frame;
    }
    const int64_t now = NowNs();
    const int calib_camera = calib_camera_.load(std::memory_order_relaxed);
    if (frame->images && calib_camera >= 0 &&
        calib_camera < static_cast<int>(frame->cameras.size()))
      calib_->Offer(calib_camera, frame->cameras[calib_camera].image, frame->t_capture_ns);
    if (frame->images) SendImages(*frame, now);
    SendState(*frame, now);
  }
}

void Console::SendImages(const ConsoleFrame& frame, int64_t now_ns) {
  // Distinct views over every watcher, each drawn and encoded once.
  std::map<std::string, std::pair<ViewSpec, std::vector<uint64_t>>> views;
  {
    std::lock_guard<std::mutex> lock(state_mu_);
    for (const auto& [id, watched] : watchers_by_id_) {
      for (const ViewSpec& v : watched) {
        if (v.kind == ViewSpec::Kind::kColour && v.colour >= static_cast<int>(frame.colours.size()))
          continue;  // the colour classes changed since the watch
        auto& entry = views[v.Key(frame.colours)];
        entry.first = v;
        entry.second.push_back(id);
      }
    }
  }
  for (auto& [key, entry] : views) {
    const ViewSpec& spec = entry.first;
    const CameraSample& sample = frame.cameras[spec.camera];
    if (sample.image.empty()) continue;
    int64_t& due = next_image_ns_[key];
    if (now_ns < due) continue;
    due = NextDue(due, now_ns, PeriodNs(options_.image_rate_hz));
    const std::string jpeg =
        EncodeJpeg(DrawCameraView(sample, spec, frame.colours), options_.jpeg_quality);
    JsonWriter h;
    h.BeginObject()
        .Key("camera")
        .Int(spec.camera)
        .Key("view")
        .String(ViewKindName(spec.kind))
        .Key("key")
        .String(key)
        .Key("seq")
        .Uint(sample.seq)
        .Key("t_capture_ns")
        .Int(sample.t_capture_ns)
        .Key("width")
        .Int(sample.image.cols)
        .Key("height")
        .Int(sample.image.rows)
        .EndObject();
    WsMessage m{true, ImageMessage(h.str(), jpeg), "img/" + key};
    for (uint64_t id : entry.second) server_->Send(id, m);
    rate_images_ += 1;
    rate_bytes_ += m.data->size() * entry.second.size();
  }
  // Forget the rate state of views no one watches any more.
  for (auto it = next_image_ns_.begin(); it != next_image_ns_.end();)
    it = views.count(it->first) ? std::next(it) : next_image_ns_.erase(it);
}

void Console::SendState(const ConsoleFrame& frame, int64_t now_ns) {
  if (now_ns - rate_window_ns_ >= 1'000'000'000) {
    const double s = rate_window_ns_ == 0 ? 1.0 : NsToSeconds(now_ns - rate_window_ns_);
    images_per_s_ = rate_images_ / s;
    bytes_per_s_ = rate_bytes_ / s;
    rate_images_ = rate_bytes_ = 0;
    rate_window_ns_ = now_ns;
  }
  if (now_ns < next_state_ns_ || watchers_.load(std::memory_order_relaxed) == 0) return;
  next_state_ns_ = NextDue(next_state_ns_, now_ns, PeriodNs(options_.state_rate_hz));
  WsMessage m{false, std::make_shared<const std::string>(StateJson(frame)), "state"};
  std::vector<uint64_t> ids;
  {
    std::lock_guard<std::mutex> lock(state_mu_);
    for (const auto& [id, views] : watchers_by_id_) ids.push_back(id);
  }
  for (uint64_t id : ids) server_->Send(id, m);
  rate_bytes_ += m.data->size() * ids.size();
}

}  // namespace cvbar
