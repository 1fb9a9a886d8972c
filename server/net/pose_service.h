// The daemon's side of the pose service: what the network layer calls to
// answer queries. Implemented by the daemon, called from the network thread;
// implementations must be thread-safe and must not block for long.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar {

class PoseService {
 public:
  virtual ~PoseService() = default;
  virtual ServerInfo Info() const = 0;
  // Pose of one object; at_ns empty: the latest; otherwise interpolated from
  // history or predicted forward (within the configured limit).
  virtual Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns) = 0;
  virtual std::vector<ObjectInfo> ListObjects() = 0;
  virtual Stats GetStats() = 0;
  virtual WorldSnapshot GetWorld() = 0;
  virtual Result<TeachResult> Teach(const TeachRequest& request) = 0;
};

}  // namespace cvbar
