#include "calib/board_views.h"

#include <glob.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <thread>

#include "server/sources/recording.h"
#include "server/sources/v4l2_source.h"

namespace cvbar {
namespace {

constexpr int kMaxImages = 10000;

std::string SizeText(cv::Size s) {
  return std::to_string(s.width) + "x" + std::to_string(s.height);
}

// The detection, or an empty observation named `name` when there is no
// board; other errors pass.
Result<BoardObservation> DetectOrEmpty(const cv::Mat& image, const BoardSpec& board,
                                       const std::string& name) {
  Result<BoardObservation> v = DetectBoardView(image, board, name);
  if (v.ok() || v.status().code() != StatusCode::kNotFound) return v;
  BoardObservation empty;
  empty.name = name;
  return empty;
}

std::string Join(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

}  // namespace

Result<std::vector<std::string>> GlobImages(const std::string& flag, const std::string& pattern) {
  glob_t g{};
  const int rc = ::glob(pattern.c_str(), GLOB_ERR, nullptr, &g);  // sorted by glob(3)
  std::vector<std::string> out;
  if (rc == 0)
    for (size_t k = 0; k < g.gl_pathc; ++k) out.emplace_back(g.gl_pathv[k]);
  globfree(&g);
  const std::string what = "--" + flag + " '" + pattern + "': ";
  if (rc == GLOB_NOMATCH || (rc == 0 && out.empty())) return NotFound(what + "no file matches");
  if (rc != 0) return Unavailable(what + "cannot read the folder");
  if (out.size() > static_cast<size_t>(kMaxImages))
    return InvalidArgument(what + std::to_string(out.size()) + " files, at most " +
                           std::to_string(kMaxImages));
  return out;
}

Result<std::vector<BoardObservation>> DetectBoardImages(const std::vector<std::string>& files,
                                                        const BoardSpec& board, cv::Size* size) {
  // Detection dominates a calibration's time and each image is independent:
  // one worker per core, results in file order, and the first failing file
  // in that order is the one reported.
  struct Slot {
    cv::Size size;
    Result<BoardObservation> view = Status(StatusCode::kInternal, "not detected");
  };
  std::vector<Slot> slots(files.size());
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t k; (k = next.fetch_add(1)) < files.size();) {
      cv::Mat image = cv::imread(files[k], cv::IMREAD_GRAYSCALE);
      if (image.empty()) {
        slots[k].view = DataLoss(files[k] + ": cannot read the image");
        continue;
      }
      slots[k].size = image.size();
      slots[k].view = DetectOrEmpty(image, board, files[k]);
    }
  };
  const size_t workers =
      std::min<size_t>(files.size(), std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (size_t w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();

  std::vector<BoardObservation> views;
  for (size_t k = 0; k < files.size(); ++k) {
    if (!slots[k].view.ok()) return slots[k].view.status();
    if (k == 0) {
      *size = slots[k].size;
    } else if (slots[k].size != *size) {
      return InvalidArgument(files[k] + ": " + SizeText(slots[k].size) + ", but " + files[0] +
                             " is " + SizeText(*size));
    }
    views.push_back(std::move(*slots[k].view));
  }
  return views;
}

double CornerMotionRms(const BoardObservation& a, const BoardObservation& b, int* common) {
  std::vector<int> ids;
  std::vector<cv::Point2f> pa, pb;
  CommonCorners(a, b, &ids, &pa, &pb);
  if (common) *common = static_cast<int>(ids.size());
  if (ids.size() < 4) return std::numeric_limits<double>::infinity();
  double sum = 0;
  for (size_t k = 0; k < pa.size(); ++k) {
    const cv::Point2f d = pa[k] - pb[k];
    sum += d.dot(d);
  }
  return std::sqrt(sum / pa.size());
}

Result<std::vector<BoardObservation>> DetectBoardVideo(const std::string& path,
                                                       const VideoViewOptions& o,
                                                       const BoardSpec& board, cv::Size* size) {
  if (o.every < 1) return InvalidArgument("--every: must be >= 1");
  cv::VideoCapture capture;
  // FFmpeg only: the other backends would take a missing file for an image
  // sequence pattern or a GStreamer URI, and print their own warnings.
  try {
    if (access(path.c_str(), R_OK) != 0 || !capture.open(path, cv::CAP_FFMPEG))
      return NotFound("--video " + path + ": cannot open");
  } catch (const cv::Exception& e) {
    return NotFound("--video " + path + ": cannot open: " + e.what());
  }
  std::vector<BoardObservation> views;
  cv::Mat frame;
  *size = cv::Size();
  for (int k = 0;; ++k) {
    if (k >= o.max_frames)
      return InvalidArgument("--video " + path + ": more than " + std::to_string(o.max_frames) +
                             " frames");
    try {
      if (!capture.grab()) break;  // the end
      if (k % o.every != 0) continue;
      if (!capture.retrieve(frame) || frame.empty())
        return DataLoss(path + "#frame " + std::to_string(k) + ": cannot decode");
    } catch (const cv::Exception& e) {
      return DataLoss(path + "#frame " + std::to_string(k) + ": cannot decode: " + e.what());
    }
    const std::string name = path + "#frame " + std::to_string(k);
    if (size->empty()) {
      *size = frame.size();
    } else if (frame.size() != *size) {
      return InvalidArgument(name + ": " + SizeText(frame.size()) + ", but frame 0 is " +
                             SizeText(*size));
    }
    Result<BoardObservation> v = DetectOrEmpty(frame, board, name);
    if (!v.ok()) return v.status();
    if (v->corners.empty()) continue;
    if (!views.empty() && CornerMotionRms(*v, views.back()) < o.min_motion_px) continue;
    views.push_back(std::move(*v));
  }
  if (size->empty()) return DataLoss("--video " + path + ": no frame decodes");
  return views;
}

bool LiveViewSelector::Offer(const BoardObservation& d, const std::string& prefix) {
  if (done()) return false;
  if (d.corners.empty()) {
    still_ = 0;
    last_ = {};
    return false;
  }
  still_ = CornerMotionRms(d, last_) < options_.still_px ? still_ + 1 : 0;
  last_ = d;
  if (still_ < options_.still_frames) return false;
  for (const BoardObservation& k : kept_)
    if (CornerMotionRms(d, k) < options_.min_motion_px) return false;
  BoardObservation v = d;
  v.name = prefix + "#view " + std::to_string(kept_.size());
  kept_.push_back(std::move(v));
  return true;
}

Result<std::vector<BoardObservation>> DetectBoardDevice(
    const std::string& device, const LiveViewOptions& o, const BoardSpec& board, cv::Size* size,
    const std::function<void(const std::string&)>& progress) {
  if (o.views < 1 || o.views > 1000) return InvalidArgument("--views: must be in [1, 1000]");
  V4l2Camera camera;
  V4l2Camera::Request request;
  request.device = device;
  request.fps = 30;
  CVBAR_RETURN_IF_ERROR(camera.Open(request));
  LiveViewSelector selector(o);
  *size = cv::Size();
  auto last_frame = std::chrono::steady_clock::now();
  for (uint64_t k = 0; !selector.done(); ++k) {
    uint64_t skipped = 0;
    Result<CameraFrame> frame = camera.Read(0.5, &skipped);
    if (!frame.ok()) {
      if (frame.status().code() == StatusCode::kDataLoss) continue;  // one bad frame
      if (frame.status().code() != StatusCode::kDeadlineExceeded) return frame.status();
      const double idle =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - last_frame).count();
      if (idle > o.timeout_s)
        return Unavailable(device + ": no frame for " + std::to_string(idle) + " s");
      continue;
    }
    last_frame = std::chrono::steady_clock::now();
    if (size->empty()) *size = frame->image.size();
    Result<BoardObservation> v =
        DetectOrEmpty(frame->image, board, device + "#frame " + std::to_string(k));
    if (!v.ok()) return v.status();
    if (selector.Offer(*v, device) && progress) {
      const BoardObservation& kept = selector.kept().back();
      progress(kept.name + ": " + std::to_string(kept.corners.size()) + " corners, " +
               std::to_string(selector.kept().size()) + "/" + std::to_string(o.views) + " views");
    }
  }
  return selector.kept();
}

Result<BoardViewSets> LoadRecordingViewSets(const std::string& path,
                                            const std::vector<std::string>& cameras,
                                            const BoardSpec& board, double min_motion_px) {
  CVBAR_RETURN_IF_ERROR(board.Check());
  Result<std::unique_ptr<RecordingReader>> reader = RecordingReader::Open(path);
  if (!reader.ok()) return reader.status();
  const RecordingHeader& header = (*reader)->header();
  std::vector<std::string> all;
  for (const RecordingCamera& c : header.cameras) all.push_back(c.name);
  BoardViewSets out;
  std::vector<size_t> index;  // into the recording's cameras
  for (const std::string& name : cameras.empty() ? all : cameras) {
    size_t k = 0;
    while (k < all.size() && all[k] != name) ++k;
    if (k == all.size())
      return NotFound(path + ": no camera '" + name + "' (cameras: " + Join(all) + ")");
    index.push_back(k);
    out.cameras.push_back(name);
    out.sizes.emplace_back();
  }
  std::vector<BoardObservation> last;  // the last kept set
  for (;;) {
    Result<FrameSet> set = (*reader)->Next();
    if (!set.ok()) {
      if (set.status().code() == StatusCode::kOutOfRange) break;
      return set.status();
    }
    const uint64_t k = (*reader)->frame_index() - 1;
    std::vector<BoardObservation> views;
    bool any = false, changed = last.empty();
    for (size_t c = 0; c < index.size(); ++c) {
      const std::string name = path + "#set " + std::to_string(k) + "/" + out.cameras[c];
      BoardObservation v;
      v.name = name;
      if (index[c] < set->frames.size() && set->frames[index[c]].ok()) {
        const cv::Mat& image = set->frames[index[c]].image;
        if (out.sizes[c].empty()) {
          out.sizes[c] = image.size();
        } else if (image.size() != out.sizes[c]) {
          return InvalidArgument(name + ": " + SizeText(image.size()) +
                                 ", but earlier frames are " + SizeText(out.sizes[c]));
        }
        Result<BoardObservation> d = DetectOrEmpty(image, board, name);
        if (!d.ok()) return d.status();
        v = std::move(*d);
      }
      any = any || !v.corners.empty();
      if (!last.empty()) {
        const bool a = v.corners.empty(), b = last[c].corners.empty();
        if (a != b || (!a && CornerMotionRms(v, last[c]) >= min_motion_px)) changed = true;
      }
      views.push_back(std::move(v));
    }
    if (!any || !changed) continue;
    last = views;
    out.sets.push_back(std::move(views));
  }
  return out;
}

Result<std::vector<std::string>> RecordingCameraNames(const std::string& path) {
  Result<std::unique_ptr<RecordingReader>> reader = RecordingReader::Open(path);
  if (!reader.ok()) return reader.status();
  std::vector<std::string> names;
  for (const RecordingCamera& c : (*reader)->header().cameras) names.push_back(c.name);
  return names;
}

Result<std::vector<BoardObservation>> DetectBoardRecording(const std::string& path,
                                                           const std::string& camera,
                                                           const BoardSpec& board, cv::Size* size) {
  std::vector<std::string> names;
  if (!camera.empty()) {
    names.push_back(camera);
  } else {
    Result<std::vector<std::string>> all = RecordingCameraNames(path);
    if (!all.ok()) return all.status();
    if (all->size() != 1)
      return InvalidArgument("--recording " + path + ": " + std::to_string(all->size()) +
                             " cameras (" + Join(*all) + "): pick one with --camera");
  }
  Result<BoardViewSets> sets = LoadRecordingViewSets(path, names, board);
  if (!sets.ok()) return sets.status();
  std::vector<BoardObservation> views;
  for (std::vector<BoardObservation>& s : sets->sets)
    if (!s[0].corners.empty()) views.push_back(std::move(s[0]));
  *size = sets->sizes[0];
  return views;
}

Result<std::vector<std::string>> SplitNames(const std::string& flag, const std::string& text) {
  std::vector<std::string> out;
  size_t start = 0;
  for (;;) {
    const size_t comma = text.find(',', start);
    const std::string item = text.substr(start, comma - start);
    if (item.empty())
      return InvalidArgument((flag.empty() ? "" : "--" + flag + " ") + "'" + text +
                             "': an empty name");
    out.push_back(item);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace cvbar
