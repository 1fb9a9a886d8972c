// WorldSink: keeps the world model's real nodes on the poses of the tracked
// objects that drive them (world_model.h). A TrackerSink.
#pragma once

#include "server/trackd/sink.h"
#include "server/trackd/world_model.h"

namespace cvbar {

class WorldSink final : public TrackerSink {
 public:
  explicit WorldSink(WorldModel* world) : world_(world) {}  // `world` outlives the sink
  Status Push(const TrackerOutput& output) override {
    world_->UpdateFromPoses(output.poses);
    return OkStatus();
  }
  Status Stop() override {
    world_ = nullptr;
    return OkStatus();
  }

 private:
  WorldModel* world_;
};

}  // namespace cvbar
