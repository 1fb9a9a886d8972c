#include "server/trackd/pose_dump_sink.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "server/base/pose_json.h"

namespace cvbar {

Result<std::unique_ptr<PoseDumpSink>> PoseDumpSink::Create(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "we");
  if (!f) return Unavailable(path + ": cannot create: " + std::strerror(errno));
  return std::unique_ptr<PoseDumpSink>(new PoseDumpSink(path, f));
}

PoseDumpSink::~PoseDumpSink() { (void)Stop(); }

Status PoseDumpSink::Push(const TrackerOutput& output) {
  if (!file_) return FailedPrecondition(path_ + ": pose dump already closed");
  line_ = PoseFrameJson(output.poses, /*with_publish_time=*/false);
  line_ += '\n';
  if (std::fwrite(line_.data(), 1, line_.size(), file_) != line_.size() ||
      std::fflush(file_) != 0) {
    return Unavailable(path_ + ": write failed: " + std::strerror(errno));
  }
  return OkStatus();
}

Status PoseDumpSink::Stop() {
  if (!file_) return OkStatus();
  Status s;
  if (std::fflush(file_) != 0 || ::fsync(fileno(file_)) != 0)
    s = Unavailable(path_ + ": final write failed: " + std::strerror(errno));
  if (std::fclose(file_) != 0 && s.ok())
    s = Unavailable(path_ + ": close failed: " + std::strerror(errno));
  file_ = nullptr;
  return s;
}

}  // namespace cvbar
