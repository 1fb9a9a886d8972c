// RecordingSource: a recording replayed as a FrameSource, as fast as it
// reads or on the recorded clock (recording.h).
#include "server/base/clock.h"
#include "server/sources/recording.h"

namespace cvbar {

RecordingSource::RecordingSource(Options options) : options_(std::move(options)) {}

std::string RecordingSource::Describe() const {
  return "recording(" + options_.path + (options_.realtime ? ", real-time" : "") + ")";
}

int RecordingSource::camera_count() const {
  return reader_ ? static_cast<int>(reader_->header().cameras.size()) : 0;
}

Status RecordingSource::Start() {
  if (reader_) return FailedPrecondition("recording: already started");
  if (options_.path.empty()) return InvalidArgument("source.recording.path: missing");
  CVBAR_ASSIGN_OR_RETURN(reader_, RecordingReader::Open(options_.path));
  std::vector<std::string> names;
  for (const auto& c : reader_->header().cameras) names.push_back(c.name);
  board_ = std::make_unique<StatusBoard>(names);
  for (int c = 0; c < board_->size(); ++c) board_->SetConnected(c, true);
  start_ns_ = MonotonicNowNs();
  return OkStatus();
}

std::vector<CameraStatus> RecordingSource::camera_status() const {
  return board_ ? board_->Snapshot() : std::vector<CameraStatus>{};
}

Result<FrameSet> RecordingSource::Next() {
  if (!reader_) return FailedPrecondition("recording: Next() before Start()");
  if (stop_.stopped()) return Status(StatusCode::kCancelled, "recording: stopped");
  Result<FrameSet> set = reader_->Next();
  if (!set.ok()) {
    if (set.status().code() == StatusCode::kDataLoss) {
      for (int c = 0; c < board_->size(); ++c) board_->SetError(c, set.status().message());
    }
    return set;
  }
  if (first_) first_t_ns_ = set->t_capture_ns, first_ = false;
  if (options_.realtime && !stop_.SleepUntil(start_ns_ + (set->t_capture_ns - first_t_ns_)))
    return Status(StatusCode::kCancelled, "recording: stopped");
  const int64_t now = MonotonicNowNs();
  for (size_t c = 0; c < set->frames.size(); ++c) {
    if (set->frames[c].ok()) {
      board_->Delivered(static_cast<int>(c), now);
    } else {
      board_->Dropped(static_cast<int>(c));
    }
  }
  return set;
}

}  // namespace cvbar
