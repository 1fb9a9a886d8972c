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
// Clock sync: Connect() runs clock_sync_burst NTP-style exchanges
// (client/pose/clock_sync.h), and later calls send one more every
// clock_sync_interval_ms (a reply that waited in the socket until the next
// call has a long round trip and loses in the minimum-delay filter). clock()
// says daemon = client + offset_ns, within uncertainty_ns; GetPoseAtClientTime
// takes a time on this client's clock (Options::now_ns).
//
// Subscription options (Options::max_rate_hz, objects, by_id, udp) go with
// Subscribe(). by_id frames carry ids; the client maps them back to names
// from the server's descriptions, so callers always see names.
//
// UDP (Options::udp; proto/README.md, "The UDP stream"): the frames arrive
// as datagrams on a local UDP port, bound on the TCP connection's interface
// and connected to the daemon's UDP endpoint from its Hello (the TCP peer's
// address, Hello.udp_port), so datagrams from any other address or port are
// never read. Subscribe() sends the Subscribe, then a UdpHandshake carrying
// the session's Hello.udp_nonce from that socket, resent every 100 ms until
// the daemon answers; it returns once answered, or after udp_fallback_ms
// without an answer, having subscribed again over TCP (and logged it). Later
// calls renew the handshake every Hello.udp_lease_ms / 5 (the daemon stops
// sending to an endpoint that does not, so a client that stops calling gets
// its frames over TCP). A datagram without the session's nonce is dropped
// unread (udp_rejected). A daemon whose Hello has no nonce (older) gets a
// TCP subscription.
//
// stream_seq (proto/datagram.h, StreamSeqTracker): stream_stats() counts
// frames lost (gaps in the server's per-subscriber stream_seq, UDP or TCP)
// and stale ones (older or repeated stream_seq, or far out of sequence:
// ignored); a sequence that jumped is followed after a few frames in order
// (frames_resynced), never frozen.
//
// Access: when the server's Hello says auth_required, Connect() (and every
// reconnect) sends Options::token at once; a missing or refused token fails
// Connect() with UNAUTHENTICATED naming the server. Teach and SetParameter
// with a read token return the server's PERMISSION_DENIED.
//
// Not thread-safe: use one client per thread.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/pose/clock_sync.h"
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
    // Travels in clear: see server/net/README.md, Security model.
    std::string token = "";
    // Largest frame accepted from the server (bytes); must be in [1, 2^30].
    size_t max_frame_bytes = size_t{1} << 20;
    // Subscription (sent with Subscribe()).
    double max_rate_hz = 0;              // at most this many frames/s, newest wins; 0: every frame
    std::vector<std::string> objects{};  // only these objects; empty: all
    bool by_id = false;                  // compact frames: ids on the wire, names resolved here
    bool udp = false;                    // frames as UDP datagrams; TCP for the rest
    int udp_port = 0;                    // with udp: local port to bind; 0: ephemeral
    int udp_fallback_ms = 1000;          // no answer to the UDP handshake this long: TCP
    // Clock sync.
    int clock_sync_burst = 8;           // exchanges on connect; 0: none
    int clock_sync_interval_ms = 1000;  // one more this often, during calls; 0: never
    std::function<int64_t()> now_ns{};  // the client's clock, ns; empty: CLOCK_MONOTONIC
    // Tests: sees each checked datagram's stream_seq (0: the handshake's
    // answer); true drops it as if lost.
    std::function<bool(uint64_t stream_seq)> drop_datagram_for_test{};
    // INVALID_ARGUMENT naming the field ("pose_client.port: ..."); Connect() runs it.
    Status Check() const;
  };

  // Frame stream accounting, this connection.
  struct StreamStats {
    uint64_t frames_received = 0;  // frames taken (TCP and UDP)
    uint64_t frames_lost = 0;      // stream_seq gaps
    uint64_t frames_stale = 0;     // older, repeated or far-off stream_seq (not shown)
    uint64_t frames_resynced = 0;  // times a far-off stream_seq was followed (in order, 3 in a row)
    uint64_t udp_rejected = 0;     // datagrams dropped unread: not the daemon's, wrong nonce
    uint64_t udp_datagrams = 0;    // frames taken from datagrams
    uint64_t udp_fallbacks = 0;    // times no datagram came and TCP took over
    bool udp_active = false;       // frames are expected over UDP now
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

  // Starts the PoseFrame stream on this connection; with udp, also the UDP
  // handshake (waits up to udp_fallback_ms for the daemon's answer, then
  // streams over TCP instead). kUnavailable when the connection is lost.
  Status Subscribe();
  // Newest PoseFrame received; waits up to timeout_ms for one that is newer
  // than the last returned. kDeadlineExceeded on timeout.
  Result<PoseFrame> NextFrame(int timeout_ms);

  Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns = {});
  // GetPose at `client_ns` on this client's clock (Options::now_ns), mapped
  // to the daemon's. FAILED_PRECONDITION when there is no clock estimate.
  Result<ObjectPose> GetPoseAtClientTime(const std::string& name, int64_t client_ns);

  // The daemon's clock as seen from here (samples 0: no estimate yet).
  ClockEstimate clock() const;
  // Runs `exchanges` clock exchanges now (blocking, query_timeout_ms each).
  Status SyncClock(int exchanges);
  int64_t ToDaemonTime(int64_t client_ns) const;  // client_ns + offset
  int64_t ToClientTime(int64_t daemon_ns) const;  // daemon_ns - offset
  int64_t NowNs() const;                          // this client's clock

  StreamStats stream_stats() const;
  int udp_local_port() const;  // the bound UDP port; 0: none
  Result<std::vector<ObjectInfo>> ListObjects();
  Result<Stats> GetStats();
  Result<WorldSnapshot> GetWorld();
  Result<TeachResult> Teach(const TeachRequest& request);
  // Changes a run-time tracking parameter (control token); returns it as now
  // in force. NOT_FOUND: unknown key; INVALID_ARGUMENT: refused value.
  Result<Parameter> SetParameter(const std::string& key, const std::string& value);
  Result<std::vector<Parameter>> ListParameters();
  // The frame lock's swap barrier (server/net/README.md, "Swap barrier"):
  // reports that this member finished request.frame of request.group and
  // waits for the release -- all request.members sessions reported it
  // (complete), or request.deadline_ns (daemon clock; 0: 1 s) passed, or the
  // frame was already released (complete false, arrived 0: skip ahead).
  // Waits up to the deadline (mapped through clock(); 1 s without an
  // estimate) plus query_timeout_ms. INVALID_ARGUMENT naming the field for a
  // bad group, members or deadline; UNIMPLEMENTED from an older daemon.
  Result<SwapBarrierResult> SwapBarrier(const SwapBarrierRequest& request);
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
