// PoseService: what the network layer (PoseServer, server/net) calls to
// answer queries; the daemon implements it. Every method is called on the
// server's io thread, so implementations must be thread-safe and must return
// quickly: while one runs, no client is served. Work that takes long (Teach
// reads pixels, takes the tracker and writes the config file) is therefore
// asynchronous: it answers through a callback, from any thread, later.
#pragma once

#include <cstdint>
#include <functional>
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
  // The daemon's health, typed. `server` may be left empty: the server fills
  // it from its own counters before the figures are flattened for the wire.
  virtual DaemonStats GetStats() = 0;
  virtual WorldSnapshot GetWorld() = 0;
  // Starts teaching a marker's colour and returns at once. `done` must be
  // called exactly once, from any thread, now or later (also after the server
  // stopped: the reply is then dropped, as it is for a client that left).
  virtual void Teach(const TeachRequest& request,
                     std::function<void(Result<TeachResult>)> done) = 0;
  // Changes a tracking parameter at run time (the server lets only the
  // control role call it). Returns the parameter as now in force. NOT_FOUND:
  // unknown key; INVALID_ARGUMENT naming key and value: refused by the same
  // checks as the config file. The default: UNIMPLEMENTED.
  virtual Result<Parameter> SetParameter(const std::string& key, const std::string& value) {
    (void)value;
    return Status(StatusCode::kUnimplemented, "set parameter '" + key + "': not supported");
  }
  // The parameters SetParameter accepts, with their values now. Default: none.
  virtual std::vector<Parameter> ListParameters() { return {}; }
};

}  // namespace cvbar
