// PoseClient::Impl: the client's state and its internal calls, shared by the
// library's own files only (not in cvbar_poseclient's HEADERS: users see
// pose_client.h). Each group of calls names the file that defines it:
//   pose_client.cc            Options, connecting (Dial, Hello, auth), reconnect
//   pose_client_transport.cc  sending, the read loop (WaitFor) and the dispatch
//   pose_client_calls.cc      Query/Reply calls and the clock sync exchanges
//   pose_client_stream.cc     the subscription: frames, stream_seq, UDP receive
//
// Design: no background thread. Every call drives the client's own
// io_context with a deadline (io_context::run_until), so a call either
// completes or returns kDeadlineExceeded, and nothing runs between calls.
// Before waiting, each call drains whatever the socket already holds
// (non-blocking reads) so PoseFrames never pile up behind a slow caller: only
// the newest one is kept (as a proto, converted when returned). The chores a
// background thread would do -- the periodic ClockSync, the UDP-to-TCP
// fallback -- run inside whichever call is waiting when they fall due.
#pragma once

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
// clang-format off
#include <utility>  // before Asio: its awaitable.hpp uses std::exchange unincluded
#include <boost/asio.hpp>
// clang-format on

#include "client/pose/clock_sync.h"
#include "client/pose/pose_client.h"
#include "proto/datagram.h"
#include "proto/framing.h"
#include "server/base/clock.h"

namespace cvbar {

struct PoseClient::Impl {
  using tcp = boost::asio::ip::tcp;
  using udp = boost::asio::ip::udp;
  using Clock = std::chrono::steady_clock;

  static constexpr size_t kReadChunkBytes = 64 * 1024;
  // Bound on one drain pass so a flood of frames cannot starve the caller.
  static constexpr int kMaxDrainChunks = 64;
  // UdpHandshake resend interval until the daemon answers; afterwards the
  // handshake is renewed every lease / 5 (Hello.udp_lease_ms).
  static constexpr int kUdpHandshakeRetryMs = 100;

  static std::string ErrorText(const boost::system::error_code& ec) {
    std::string s = ec.message();
    if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
    return s;
  }

  static Clock::time_point DeadlineAfter(int ms) {
    return Clock::now() + std::chrono::milliseconds(ms);
  }

  explicit Impl(Options o)
      : options(std::move(o)),
        where(options.host + ":" + std::to_string(options.port)),
        decoder(FrameDecoder::Options{
            std::clamp<size_t>(options.max_frame_bytes, 1, size_t{1} << 30)}) {}

  Options options;
  std::string where;  // "127.0.0.1:7700"
  boost::asio::io_context io;
  tcp::socket socket{io};
  FrameDecoder decoder;
  std::array<char, kReadChunkBytes> buf;

  bool connected = false;
  bool subscribed = false;         // this connection sent Subscribe
  bool want_subscription = false;  // Reconnect() restores it
  bool got_hello = false;
  ServerInfo info;
  std::string role;     // granted by the server's AuthResult
  Status server_error;  // a top-level Error the server sent before closing
  Status lost_reason;   // why the last connection ended

  uint64_t next_request_id = 1;
  uint64_t pending_id = 0;
  std::optional<v1::Reply> reply;

  v1::PoseFrame newest;
  uint64_t frames_received = 0;  // this connection
  uint64_t frames_returned = 0;  // frames_received when NextFrame last returned
  std::optional<WorldSnapshot> world;

  // Clock sync: exchanges in flight (request id -> t0) and the filter.
  ClockSync sync;
  std::map<uint64_t, int64_t> clock_pending;
  bool clock_unsupported = false;  // the server answered ClockSync with an error
  Clock::time_point next_clock_sync;
  int64_t connected_ns = 0;  // client clock when the TCP connect began (Hello's t0)

  // Subscription state: by_id names, stream accounting, UDP.
  std::map<uint32_t, std::string> id_names;
  uint64_t descriptions_version = 0;
  StreamSeqTracker stream_seq;
  PoseClient::StreamStats stream;
  // UDP (proto/datagram.h): what the Hello offered (the daemon's UDP port,
  // this session's nonce, the lease), the socket (bound here, connected to
  // the daemon's exact UDP endpoint), and the handshake's state.
  uint16_t udp_server_port = 0;
  std::string udp_nonce;
  int udp_lease_ms = 0;
  udp::socket usock{io};
  udp::endpoint userver;  // the only sender whose datagrams are read
  udp::endpoint usender;
  std::array<char, 65536> ubuf;
  std::string udp_handshake;                          // the datagram we send
  bool udp_acked = false;                             // the daemon answered it
  std::optional<Clock::time_point> udp_fallback_at;   // set while no datagram came yet
  std::optional<Clock::time_point> udp_handshake_at;  // next (re)send; set while UDP is on

  int64_t Now() const { return options.now_ns ? options.now_ns() : MonotonicNowNs(); }

  // ---- connection (pose_client.cc)
  void CloseSocket();
  Status Lost(const std::string& why);
  void ResetSessionState();
  Status Dial();
  Status Authenticate(Clock::time_point deadline);
  Status Reconnect();
  Status Ensure();
  bool Retryable(const Status& s, int attempt) const;

  // ---- transport (pose_client_transport.cc)
  bool RunUntil(const bool& done, Clock::time_point deadline, const std::function<void()>& cancel);
  Status Send(const v1::Message& m, Clock::time_point deadline);
  Status WaitFor(const std::function<bool()>& ready, Clock::time_point deadline);
  Status Process();
  Status Drain();
  Status ReadOnce(Clock::time_point deadline);
  Status ReadTcpOnce(Clock::time_point deadline);

  // ---- calls and clock sync (pose_client_calls.cc)
  // timeout_ms < 0: Options::query_timeout_ms.
  Result<v1::Reply> Call(v1::Query query, const char* what, int timeout_ms = -1);
  static Status WrongKind(const char* what, const v1::Reply& r);
  Status SendClockSync(uint64_t* id);
  Status SyncClock(int exchanges);
  void MaybeSyncClock();
  void OnClockReply(const v1::Reply& r, int64_t t0);

  // ---- subscription: frames and UDP (pose_client_stream.cc)
  Status SendSubscribe(bool udp = true);
  bool TakeStreamSeq(uint64_t seq);
  void TakeFrame(v1::PoseFrame* f);
  void TakeDescriptions(const v1::ObjectDescriptions& d);
  bool NewestHasUnknownIds() const;
  PoseFrame NewestFrame() const;
  void TakeDatagram(size_t n);
  std::chrono::milliseconds UdpRenewInterval() const;
  void MaybeSendUdpHandshake();
  void CloseUdp();
  void DrainUdp();
  Status OpenUdp();
  Status MaybeFallBackToTcp();
};

}  // namespace cvbar
