// ConsoleSink: the daemon's side of the operator console (server/console,
// console.h). On the tracking thread, at most the console's frame rate, it
// copies what the tracker left -- poses, figures, triangulated markers,
// blobs and, only while a browser looks, the camera images and motion masks
// -- into a ConsoleFrame and offers it to the console, which never makes it
// wait. It owns the console: Create() starts its server, Stop() ends it.
#pragma once

#include <memory>

#include "server/console/console.h"
#include "server/sources/frame_source.h"
#include "server/trackd/config.h"
#include "server/trackd/sink.h"

namespace cvbar {

class SyntheticSource;

class ConsoleSink final : public TrackerSink {
 public:
  // Starts the console (config.console; tokens from network.token_file) and
  // prints "cvbar-trackd: console on http://ADDR:PORT/" to stderr.
  static Result<std::unique_ptr<ConsoleSink>> Create(const DaemonConfig& config, const Rig& rig,
                                                     const FrameSource& source,
                                                     PoseService* service);
  Status Push(const TrackerOutput& output) override;
  Status Stop() override;
  int port() const { return console_->port(); }

 private:
  ConsoleSink() = default;
  std::unique_ptr<Console> console_;
  const SyntheticSource* synthetic_ = nullptr;  // ground truth for the reconstruction view
};

}  // namespace cvbar
