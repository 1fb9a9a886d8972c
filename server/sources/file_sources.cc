#include "server/sources/file_sources.h"

#include <sys/stat.h>

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

namespace {

// Counts a complete set as delivered by every camera; returns its capture
// time, the mean of the cameras'.
int64_t DeliverAll(const FrameSet& set, StatusBoard* board) {
  const int64_t now = MonotonicNowNs();
  int64_t sum = 0;
  for (size_t c = 0; c < set.frames.size(); ++c) {
    board->Delivered(static_cast<int>(c), now);
    sum += set.frames[c].t_capture_ns;
  }
  return sum / static_cast<int64_t>(set.frames.size());
}

bool FileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// 8-bit BGR from whatever a decoder gave (grey, BGRA, 16 bit).
cv::Mat ToBgr8(const cv::Mat& in) {
  cv::Mat m = in;
  if (m.depth() != CV_8U) {
    cv::Mat t;
    m.convertTo(t, CV_8U, m.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
    m = t;
  }
  if (m.channels() == 1) {
    cv::Mat t;
    cv::cvtColor(m, t, cv::COLOR_GRAY2BGR);
    return t;
  }
  if (m.channels() == 4) {
    cv::Mat t;
    cv::cvtColor(m, t, cv::COLOR_BGRA2BGR);
    return t;
  }
  return m;
}

}  // namespace

Status CheckFramePattern(const std::string& pattern) {
  int conversions = 0;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') continue;
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      ++i;
      continue;
    }
    size_t j = i + 1;
    while (j < pattern.size() && std::strchr("0-+ #", pattern[j]) != nullptr) ++j;
    while (j < pattern.size() && std::isdigit(static_cast<unsigned char>(pattern[j]))) ++j;
    if (j >= pattern.size() || std::strchr("diu", pattern[j]) == nullptr) {
      return InvalidArgument("bad conversion at offset " + std::to_string(i) +
                             " (only one %d-style integer is allowed)");
    }
    if (j - i > 6) return InvalidArgument("conversion too wide at offset " + std::to_string(i));
    ++conversions;
    i = j;
  }
  if (conversions != 1) {
    return InvalidArgument("needs exactly one integer conversion such as %04d (has " +
                           std::to_string(conversions) + ")");
  }
  return OkStatus();
}

std::string FormatFramePath(const std::string& pattern, int index) {
  CVBAR_CHECK(CheckFramePattern(pattern).ok());
  const int n = std::snprintf(nullptr, 0, pattern.c_str(), index);  // NOLINT: checked pattern
  std::string out(static_cast<size_t>(n) + 1, '\0');
  std::snprintf(out.data(), out.size(), pattern.c_str(), index);  // NOLINT
  out.resize(static_cast<size_t>(n));
  return out;
}

Result<TimestampTable> TimestampTable::Load(const std::string& path, int camera_count) {
  std::ifstream in(path);
  if (!in) return NotFound(path + ": cannot open timestamps file");
  TimestampTable table;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    int64_t index;
    std::vector<int64_t> times;
    int64_t t;
    const std::string where = path + ":" + std::to_string(line_no);
    if (!(ls >> index)) return InvalidArgument(where + ": expected <index> <t_ns> [<t_ns> ...]");
    while (ls >> t) times.push_back(t);
    if (!ls.eof()) return InvalidArgument(where + ": not an integer nanosecond time");
    if (times.size() == 1) times.assign(static_cast<size_t>(camera_count), times[0]);
    if (static_cast<int>(times.size()) != camera_count) {
      return InvalidArgument(where + ": expected 1 or " + std::to_string(camera_count) +
                             " times, got " + std::to_string(times.size()));
    }
    if (!table.times_.emplace(index, std::move(times)).second)
      return InvalidArgument(where + ": index " + std::to_string(index) + " repeated");
  }
  return table;
}

const std::vector<int64_t>* TimestampTable::Find(int64_t index) const {
  auto it = times_.find(index);
  return it == times_.end() ? nullptr : &it->second;
}

// ---------------------------------------------------------------------------

Status ImageSequenceSource::Options::Check() const {
  if (patterns.empty()) return InvalidArgument("source.cameras: need at least one camera");
  for (size_t i = 0; i < patterns.size(); ++i) {
    const std::string where = "source.cameras[" + std::to_string(i) + "].pattern";
    if (patterns[i].empty()) return InvalidArgument(where + ": missing");
    const Status st = CheckFramePattern(patterns[i]);
    if (!st.ok()) return InvalidArgument(where + ": " + st.message());
  }
  if (start_index < 0) return InvalidArgument("source.start_index: must be >= 0");
  if (!(fps > 0)) return InvalidArgument("source.fps: must be > 0");
  return OkStatus();
}

ImageSequenceSource::ImageSequenceSource(Options options)
    : options_(std::move(options)), board_([&] {
        std::vector<SourceCameraConfig> cams(options_.patterns.size());
        for (size_t i = 0; i < cams.size() && i < options_.names.size(); ++i)
          cams[i].name = options_.names[i];
        return CameraNames(cams, static_cast<int>(cams.size()));
      }()) {
  CVBAR_CHECK(options_.Check().ok());
}

std::string ImageSequenceSource::Describe() const {
  char rate[64];
  std::snprintf(rate, sizeof(rate), "%g Hz", options_.fps);
  return "images(" + std::to_string(camera_count()) + " cameras, " + options_.patterns[0] +
         (camera_count() > 1 ? ", ..." : "") + ", from " + std::to_string(options_.start_index) +
         ", " + (has_timestamps_ || !options_.timestamps_path.empty() ? "timestamps file" : rate) +
         ")";
}

Status ImageSequenceSource::Start() {
  if (started_) return FailedPrecondition("images: already started");
  if (!options_.timestamps_path.empty()) {
    CVBAR_ASSIGN_OR_RETURN(timestamps_,
                           TimestampTable::Load(options_.timestamps_path, camera_count()));
    has_timestamps_ = true;
  }
  started_ = true;
  start_ns_ = MonotonicNowNs();
  for (int c = 0; c < camera_count(); ++c) board_.SetConnected(c, true);
  return OkStatus();
}

Result<FrameSet> ImageSequenceSource::Next() {
  if (!started_) return FailedPrecondition("images: Next() before Start()");
  if (stop_.stopped()) return Status(StatusCode::kCancelled, "images: stopped");
  const int index = options_.start_index + static_cast<int>(k_);
  std::vector<std::string> paths;
  std::vector<bool> exists;
  int present = 0, first_present = -1, first_missing = -1;
  for (int c = 0; c < camera_count(); ++c) {
    paths.push_back(FormatFramePath(options_.patterns[static_cast<size_t>(c)], index));
    exists.push_back(FileExists(paths.back()));
    if (exists.back()) {
      ++present;
      if (first_present < 0) first_present = c;
    } else if (first_missing < 0) {
      first_missing = c;
    }
  }
  if (present == 0) {
    return OutOfRange("images: end of sequence at index " + std::to_string(index) + " (" +
                      paths[0] + " not found)");
  }
  // Nothing is returned for this index (k_ stays), so Next() repeats the error.
  auto lost = [&](int c, const std::string& why) {
    const std::string msg = paths[static_cast<size_t>(c)] + ": " + why;
    board_.SetError(c, msg);
    return DataLoss(msg);
  };
  if (first_missing >= 0) {
    return lost(first_missing,
                "missing while " + paths[static_cast<size_t>(first_present)] + " exists");
  }
  std::vector<int64_t> times(static_cast<size_t>(camera_count()));
  if (has_timestamps_) {
    const std::vector<int64_t>* t = timestamps_.Find(index);
    if (t == nullptr) {
      return DataLoss(options_.timestamps_path + ": no entry for index " + std::to_string(index) +
                      " (" + paths[0] + ")");
    }
    times = *t;
  } else {
    for (auto& t : times) t = std::llround(static_cast<double>(k_) * 1e9 / options_.fps);
  }
  if (k_ == 0) first_t_ns_ = times[0];
  if (options_.realtime && !stop_.SleepUntil(start_ns_ + (times[0] - first_t_ns_)))
    return Status(StatusCode::kCancelled, "images: stopped");

  FrameSet set;
  set.seq = static_cast<uint64_t>(k_);
  for (int c = 0; c < camera_count(); ++c) {
    CameraFrame f;
    f.seq = static_cast<uint64_t>(index);
    f.t_capture_ns = times[static_cast<size_t>(c)];
    f.origin = paths[static_cast<size_t>(c)];
    std::string why = "cannot decode image";
    try {
      const cv::Mat img = cv::imread(f.origin, cv::IMREAD_UNCHANGED);
      if (!img.empty()) f.image = ToBgr8(img);
    } catch (const cv::Exception& e) {
      why += " (" + e.err + ")";  // e.what() spans lines; err is the one-line cause
    }
    if (f.image.empty()) return lost(c, why);
    set.frames.push_back(std::move(f));
  }
  // Every camera delivered: only now is anything counted.
  set.t_capture_ns = DeliverAll(set, &board_);
  ++k_;
  return set;
}

// ---------------------------------------------------------------------------

Status VideoFileSource::Options::Check() const {
  if (paths.empty()) return InvalidArgument("source.cameras: need at least one camera");
  for (size_t i = 0; i < paths.size(); ++i) {
    if (paths[i].empty())
      return InvalidArgument("source.cameras[" + std::to_string(i) + "].path: missing");
  }
  if (!(fps >= 0)) return InvalidArgument("source.fps: must be >= 0 (0: the file's rate)");
  return OkStatus();
}

VideoFileSource::VideoFileSource(Options options)
    : options_(std::move(options)), board_([&] {
        std::vector<SourceCameraConfig> cams(options_.paths.size());
        for (size_t i = 0; i < cams.size() && i < options_.names.size(); ++i)
          cams[i].name = options_.names[i];
        return CameraNames(cams, static_cast<int>(cams.size()));
      }()) {
  CVBAR_CHECK(options_.Check().ok());
}

VideoFileSource::~VideoFileSource() { Stop(); }

std::string VideoFileSource::Describe() const {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%g Hz", fps_);
  return "video(" + std::to_string(camera_count()) + " cameras, " + options_.paths[0] +
         (camera_count() > 1 ? ", ..." : "") + ", " + (has_timestamps_ ? "timestamps file" : buf) +
         ")";
}

Status VideoFileSource::Start() {
  std::lock_guard<std::mutex> lock(mu_);
  if (started_) return FailedPrecondition("video: already started");
  if (!options_.timestamps_path.empty()) {
    CVBAR_ASSIGN_OR_RETURN(timestamps_,
                           TimestampTable::Load(options_.timestamps_path, camera_count()));
    has_timestamps_ = true;
  }
  captures_.resize(options_.paths.size());
  for (size_t i = 0; i < options_.paths.size(); ++i) {
    const std::string& path = options_.paths[i];
    if (!FileExists(path)) return NotFound(path + ": no such video file");
    bool opened = false;
    try {
      opened = captures_[i].open(path, cv::CAP_ANY);
    } catch (const cv::Exception& e) {
      return Unavailable(path + ": cannot open video: " + e.what());
    }
    if (!opened) return Unavailable(path + ": cannot open video (no decoder for it?)");
    board_.SetConnected(static_cast<int>(i), true);
  }
  fps_ = options_.fps;
  if (fps_ <= 0) {
    const double f = captures_[0].get(cv::CAP_PROP_FPS);
    fps_ = f > 0 && f < 10000 ? f : 30.0;
  }
  started_ = true;
  start_ns_ = MonotonicNowNs();
  return OkStatus();
}

void VideoFileSource::Stop() {
  stop_.Stop();
  std::lock_guard<std::mutex> lock(mu_);
  for (auto& c : captures_) c.release();
}

Result<FrameSet> VideoFileSource::Next() {
  std::lock_guard<std::mutex> lock(mu_);
  if (!started_) return FailedPrecondition("video: Next() before Start()");
  if (stop_.stopped()) return Status(StatusCode::kCancelled, "video: stopped");
  FrameSet set;
  set.seq = static_cast<uint64_t>(k_);
  std::vector<int64_t> times(static_cast<size_t>(camera_count()));
  if (has_timestamps_) {
    const std::vector<int64_t>* t = timestamps_.Find(k_);
    if (t != nullptr) times = *t;
  } else {
    for (auto& t : times) t = std::llround(static_cast<double>(k_) * 1e9 / fps_);
  }
  if (!sticky_.ok()) return sticky_;
  auto lost = [&](int c, const std::string& why) {
    sticky_ = DataLoss(options_.paths[static_cast<size_t>(c)] + ": " + why);
    board_.SetError(c, sticky_.message());
    return sticky_;
  };
  int ended = 0, first_ended = -1, first_open = -1;
  for (int c = 0; c < camera_count(); ++c) {
    CameraFrame f;
    f.seq = static_cast<uint64_t>(k_);
    f.t_capture_ns = times[static_cast<size_t>(c)];
    f.origin = options_.paths[static_cast<size_t>(c)] + " frame " + std::to_string(k_);
    cv::Mat img;
    try {
      if (captures_[static_cast<size_t>(c)].read(img) && !img.empty()) f.image = ToBgr8(img);
    } catch (const cv::Exception& e) {
      // A video cannot be re-read at the same frame: the error is sticky.
      return lost(c, "cannot decode frame " + std::to_string(k_) + " (" + e.err + ")");
    }
    if (f.image.empty()) {
      ++ended;
      if (first_ended < 0) first_ended = c;
      board_.SetConnected(c, false);
    } else if (first_open < 0) {
      first_open = c;
    }
    set.frames.push_back(std::move(f));
  }
  if (ended == camera_count()) {
    return OutOfRange("video: end of files after " + std::to_string(k_) + " frame sets");
  }
  if (ended > 0) {
    return lost(first_ended, "ended after " + std::to_string(k_) + " frames while " +
                                 options_.paths[static_cast<size_t>(first_open)] + " has frame " +
                                 std::to_string(k_));
  }
  if (has_timestamps_ && timestamps_.Find(k_) == nullptr) {
    sticky_ = DataLoss(options_.timestamps_path + ": no entry for frame " + std::to_string(k_) +
                       " (" + options_.paths[0] + ")");
    return sticky_;
  }
  if (k_ == 0) first_t_ns_ = times[0];
  if (options_.realtime && !stop_.SleepUntil(start_ns_ + (times[0] - first_t_ns_)))
    return Status(StatusCode::kCancelled, "video: stopped");
  set.t_capture_ns = DeliverAll(set, &board_);
  ++k_;
  return set;
}

}  // namespace cvbar
