// PoseClient: a blocking C++ client of cvbar-trackd's pose service.
//
// One TCP connection (Boost.Asio) carrying cvbar.v1 frames. After Connect()
// the server's Hello is in server_info(). Subscribe() starts the PoseFrame
// stream; NextFrame() returns the newest frame received (older queued frames
// are dropped, so a slow reader never lags). Queries are answered in order.
// When the connection drops, every call returns kUnavailable; Reconnect()
// (or any call with Options::auto_reconnect) dials again and restores the
// subscription.
//
//   PoseClient client({.host = "127.0.0.1", .port = 7700});
//   if (Status s = client.Connect(); !s.ok()) { ... }
//   Result<ObjectPose> head = client.GetPose("head");
//
// Errors: kUnavailable when not connected or the connection was lost (the
// message says why); kDeadlineExceeded after connect_timeout_ms /
// query_timeout_ms (a late reply is recognised by its request id and
// dropped); a query the server could not answer returns the server's code and
// message unchanged (kNotFound "no object named 'foo'"). With auto_reconnect a
// call that finds the connection lost dials once and retries once.
//
// Access: when the server's Hello says auth_required, Connect() (and every
// reconnect) sends Options::token at once; a missing or refused token fails
// Connect() with UNAUTHENTICATED naming the server. Teach and SetParameter
// with a read token return the server's PERMISSION_DENIED.
//
// Not thread-safe: use one client per thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar {

class PoseClient {
 public:
  struct Options {
    std::string host = "127.0.0.1";
    int port = 7700;
    std::string client_name = "cvbar-client";
    int connect_timeout_ms = 2000;
    int query_timeout_ms = 2000;
    bool auto_reconnect = false;
    // Access token (server/net/access.h), sent when the server requires one.
    // Travels in clear: see README, Security model.
    std::string token = "";
    // Largest frame accepted from the server (bytes); must be in [1, 2^30].
    size_t max_frame_bytes = size_t{1} << 20;
    // INVALID_ARGUMENT naming the field ("pose_client.port: ..."); Connect() runs it.
    Status Check() const;
  };

  explicit PoseClient(Options options);
  ~PoseClient();
  PoseClient(const PoseClient&) = delete;
  PoseClient& operator=(const PoseClient&) = delete;

  // Dials and reads the server's Hello. kUnavailable when nobody listens.
  Status Connect();
  Status Reconnect();
  void Close();
  bool connected() const;
  const ServerInfo& server_info() const;

  // Starts the PoseFrame stream on this connection.
  Status Subscribe();
  // Newest PoseFrame received; waits up to timeout_ms for one that is newer
  // than the last returned. kDeadlineExceeded on timeout.
  Result<PoseFrame> NextFrame(int timeout_ms);

  Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns = {});
  Result<std::vector<ObjectInfo>> ListObjects();
  Result<Stats> GetStats();
  Result<WorldSnapshot> GetWorld();
  Result<TeachResult> Teach(const TeachRequest& request);
  // Changes a run-time tracking parameter (control token); returns it as now
  // in force. NOT_FOUND: unknown key; INVALID_ARGUMENT: refused value.
  Result<Parameter> SetParameter(const std::string& key, const std::string& value);
  Result<std::vector<Parameter>> ListParameters();
  // The role the server granted ("read", "control"); "control" when it
  // requires no token; empty before Connect().
  const std::string& role() const;

  // The newest WorldSnapshot the server pushed to this subscribed
  // connection (on Subscribe and whenever the world changes); updated by any
  // call that reads from the socket. Empty until one arrived.
  const std::optional<WorldSnapshot>& latest_world() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The token a client presents: the first token of `token_file` when given
// (a line `ROLE TOKEN [NAME]` of a server token file, or a line holding only
// the token; `#` comments skipped), else the CVBAR_TOKEN environment
// variable, else empty. Errors name the file: "tokens: no token in it".
Result<std::string> ReadClientToken(const std::string& token_file);

}  // namespace cvbar
