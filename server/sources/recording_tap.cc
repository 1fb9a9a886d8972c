// RecordingTap: records what passes through another FrameSource, writing on
// a background thread behind a bounded queue (recording.h).
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "server/base/log.h"
#include "server/sources/recording.h"

namespace cvbar {

namespace {

constexpr size_t kQueueLimit = 16;

}  // namespace

RecordingTap::RecordingTap(std::unique_ptr<FrameSource> inner) : inner_(std::move(inner)) {
  CVBAR_CHECK(inner_ != nullptr);
}

RecordingTap::~RecordingTap() { Stop(); }

Status RecordingTap::StartRecording(const std::string& path, RecordingCodec codec) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (active_ || thread_.joinable()) return FailedPrecondition(path + ": already recording");
  }
  // Fail now, not at the next set, when the file cannot be created.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Unavailable(path + ": cannot create recording: " + std::strerror(errno));
  ::close(fd);
  std::lock_guard<std::mutex> lock(mu_);
  pending_path_ = path;
  pending_codec_ = codec;
  writer_.reset();
  queue_.clear();
  write_error_ = OkStatus();
  dropped_ = 0;
  closing_ = false;
  active_ = true;
  thread_ = std::thread(&RecordingTap::WriterLoop, this);
  return OkStatus();
}

void RecordingTap::WriterLoop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    cv_.wait(lock, [this] { return !queue_.empty() || closing_; });
    if (queue_.empty()) break;  // closing and drained
    FrameSet set = std::move(queue_.front());
    queue_.pop_front();
    lock.unlock();
    Status st;
    if (!writer_) {
      std::vector<std::string> names;
      for (const auto& s : inner_->camera_status()) names.push_back(s.name);
      Result<std::unique_ptr<RecordingWriter>> w =
          RecordingWriter::Create(pending_path_, HeaderFor(set, names, pending_codec_));
      if (w.ok()) {
        writer_ = std::move(w).value();
      } else {
        st = w.status();
      }
    }
    if (st.ok()) st = writer_->Append(set);
    lock.lock();
    if (!st.ok()) {
      CVBAR_LOG(kError, "sources", "recording stopped: %s", st.ToString().c_str());
      write_error_ = st;
      active_ = false;
      queue_.clear();
      break;
    }
  }
}

Result<FrameSet> RecordingTap::Next() {
  Result<FrameSet> set = inner_->Next();
  if (set.ok()) {
    std::lock_guard<std::mutex> lock(mu_);
    if (active_) {
      if (queue_.size() < kQueueLimit) {
        queue_.push_back(*set);  // shares the images, no pixel copy
        cv_.notify_all();
      } else {
        ++dropped_;
      }
    }
  }
  return set;
}

Status RecordingTap::StopRecording() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    active_ = false;
    closing_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mu_);
  Status st = write_error_;
  if (writer_) {
    const Status c = writer_->Close();
    if (st.ok()) st = c;
    writer_.reset();
  }
  if (dropped_ > 0)
    CVBAR_LOG(kWarn, "sources", "recording left out %llu sets (disk too slow)",
              static_cast<unsigned long long>(dropped_));  // NOLINT(runtime/int)
  return st;
}

bool RecordingTap::recording() const {
  std::lock_guard<std::mutex> lock(mu_);
  return active_;
}

uint64_t RecordingTap::recording_dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}

void RecordingTap::Stop() {
  inner_->Stop();
  const Status st = StopRecording();
  if (!st.ok()) CVBAR_LOG(kError, "sources", "%s", st.ToString().c_str());
}

}  // namespace cvbar
