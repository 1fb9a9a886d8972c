// PoseDumpSink: streams one JSON line per frame set to a file (--dump-poses),
// in the format server/trackd/README.md documents:
//   {"seq":0,"t_capture_ns":0,"objects":[{"name":"head",...}, ...]}
// Each line is written and flushed to the kernel as its frame set is
// tracked, so a live run that crashes or is killed keeps every line up to
// the last frame set (a stream cannot be written atomically; the file is
// created fresh, mode 0666 & ~umask, and fsynced when the run ends).
// Memory use is one line, whatever the run's length. A TrackerSink.
#pragma once

#include <cstdio>
#include <memory>
#include <string>

#include "server/trackd/sink.h"

namespace cvbar {

class PoseDumpSink final : public TrackerSink {
 public:
  // Creates (truncates) `path`; UNAVAILABLE naming the path when it cannot.
  static Result<std::unique_ptr<PoseDumpSink>> Create(const std::string& path);
  ~PoseDumpSink() override;

  Status Push(const TrackerOutput& output) override;  // a write error names the path
  Status Stop() override;                             // flushes, fsyncs, closes

 private:
  PoseDumpSink(std::string path, std::FILE* file) : path_(std::move(path)), file_(file) {}
  std::string path_;
  std::FILE* file_;
  std::string line_;  // reused
};

}  // namespace cvbar
