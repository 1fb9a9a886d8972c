// PublishSink: hands every PoseFrame to the pose server (server/net), which
// encodes it once and queues it for each subscriber without blocking, and
// pushes a new world snapshot whenever the world model's structure changes
// (and once at start). A TrackerSink; list it after the WorldSink.
#pragma once

#include <cstdint>

#include "server/net/pose_server.h"
#include "server/trackd/sink.h"
#include "server/trackd/world_model.h"

namespace cvbar {

class PublishSink final : public TrackerSink {
 public:
  // Both outlive the sink (until Stop()).
  PublishSink(PoseServer* server, const WorldModel* world)
      : server_(server), world_(world), world_version_(world->version()) {
    server_->PublishWorld(world_->Snapshot());
  }
  Status Push(const TrackerOutput& output) override {
    server_->Publish(output.poses);
    if (world_->version() != world_version_) {
      world_version_ = world_->version();
      server_->PublishWorld(world_->Snapshot());
    }
    return OkStatus();
  }
  Status Stop() override {
    server_ = nullptr;
    world_ = nullptr;
    return OkStatus();
  }

 private:
  PoseServer* server_;
  const WorldModel* world_;
  uint64_t world_version_;
};

}  // namespace cvbar
