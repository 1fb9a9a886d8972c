// PoseSession: one client connection of the PoseServer (module server/net,
// target cvbar_net; not part of its public surface, pose_server.h). Lives in
// ServerCore::sessions and in the handlers it has in flight; every member is
// touched on the io thread only.
//
// Its methods are defined by seam (server_core.h lists the files):
//   session.cc              construction, Hello, the write queue (the fast
//                           path's sendmsg, then asynchronous writes),
//                           reading, deadlines, Fail/Close
//   session_requests.cc     Subscribe and Query dispatch, access control,
//                           Teach, the swap barrier
//   subscription_fanout.cc  subscription options, the rate gate, descriptions
//                           and world snapshots into the queue
//   udp_stream.cc           the UDP stream: nonce, handshakes, lease, budget,
//                           each frame as a datagram or over TCP
#pragma once

#include <sys/uio.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "proto/cvbar.pb.h"
#include "proto/framing.h"
#include "server/base/log.h"
#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/net/access.h"
#include "server/net/send_pool.h"
#include "server/net/server_core.h"
#include "server/net/subscription.h"

namespace cvbar::net_internal {

// A client with this many replies (or other control messages) queued is not
// read from until it drains them.
constexpr size_t kMaxQueuedControl = 32;
constexpr size_t kReadChunkBytes = 16 * 1024;

class PoseSession : public std::enable_shared_from_this<PoseSession> {
  friend struct ServerCore;  // the fan-out's batch: PendingSend, FinishSend

 public:
  // Sets the socket options (no delay, send buffer, keepalive).
  PoseSession(ServerCore* core, tcp::socket socket);

  // Registers, sends Hello, arms the hello (and idle) deadline and starts
  // reading.
  void Start();

  // Sends only an Error (e.g. the server is full), then closes.
  void Reject(const Status& why);

  bool subscribed() const { return subscribed_ && !failing_ && !closed_; }

  void EnqueueFrame(const Buffer& frame);

  const SubscriptionOptions& subscription() const { return sub_; }
  const ObjectFilter& filter() const { return filter_; }

  // One published frame: rate gate first (latest wins: a frame whose slot
  // has not come is only kept, not encoded), then TCP queue or datagram.
  void OfferFrame(const std::shared_ptr<FrameEncodings>& encodings, int64_t now_ns);

  // Descriptions replace an older unsent copy (only the newest matters).
  void EnqueueDescriptions(const Buffer& b);

  void EnqueueWorld(const Buffer& world);

  // ---- the UDP stream (proto/datagram.h, proto/README.md) ----

  // A UdpHandshake carrying this session's nonce came from `from`: it is
  // taken once authenticated, and only from the TCP peer's own address
  // (false: refused; another address is logged once).
  bool MayTakeUdpHandshake(const udp::endpoint& from);

  // After MayTakeUdpHandshake: that endpoint is where datagrams go (renewed
  // now); the handshake is answered with the same datagram, within the
  // datagram budget.
  void TakeUdpHandshake(const udp::endpoint& from);

  // ICMP says `to` is unreachable: if it is this session's endpoint, stop.
  void OnUdpUnreachable(const udp::endpoint& to, int error);

  // Closes the socket now; the session leaves the server.
  void Close(const std::string& reason);

 private:
  enum class Kind { kControl, kFrame, kWorld, kDescriptions };
  struct Out {
    Kind kind;
    Buffer data;
  };

  // ---- the connection: logs, the write queue, reading (session.cc) ----

  std::string NameSuffix() const { return client_name_.empty() ? "" : " ('" + client_name_ + "')"; }

  // The per-peer log budget (ServerCore::peer_log) for a line this session
  // causes: false means drop the line. The first line after a drop says how
  // many were dropped.
  bool MayLog();

  void Uncount();

  // Replies queued or still being computed (Teach): reading pauses at
  // kMaxQueuedControl.
  size_t queued_control() const { return queue_.size() - queued_frames_ + pending_replies_; }

  void MaybeResumeReading();

  void EnqueueControl(const Buffer& b);

  // Protocol error (or rejection): the queue is replaced by one Error, the
  // write side is shut once it is sent, and the socket is drained (so the
  // peer sees the Error instead of a reset) until EOF or linger_ms.
  void Fail(const Status& why);

  void MaybeWrite();

  // The sendmsg of the write MaybeWrite gathered.
  SendJob PendingSend();

  // After the fast path's sendmsg: done, or the rest asynchronously
  // (EAGAIN, a partial write, or an error: the asynchronous write reports
  // it; closing here would pull the session out of the set the fan-out is
  // walking).
  void FinishSend(const SendJob& job);

  // Drops the first n bytes of buffers_ (already sent by the fast path).
  void ConsumeFront(size_t n);

  void NoteWriteProgress();

  void OnWrite(const boost::system::error_code& ec);

  void DoRead();

  void OnRead(const boost::system::error_code& ec, size_t n);

  // Handles buffered frames until the decoder needs more (then reads) or the
  // control queue is full (then pauses reading until writes drain it).
  void ProcessInput();

  // ---- deadlines: one timer per session, armed for the earliest one ----

  // (Re)arms the watchdog when the earliest deadline is earlier than the one
  // it waits for. Deadlines that move later need no re-arm: the watchdog
  // wakes, finds nothing due and sleeps until the new earliest.
  void ArmWatchdog();

  void OnWatchdog();

  void CountTimeout() { ++core_->timed_out; }

  // A silent client: one Error, then the usual half-close and linger.
  void TimeOut(const Status& why);

  // ---- requests (session_requests.cc) ----

  // The hello deadline is cleared only by what proves a real client: a
  // successful Authenticate (AnswerAccess), or -- once authenticated, or
  // without tokens -- a valid Subscribe or a query of a known kind. An empty
  // frame, an unknown body or a refused query leaves it running.
  void Handle(const v1::Message& msg);

  void Answer(const v1::Query& q);

  // Encodes and queues a Reply; one too large for a frame becomes an error.
  void SendReply(v1::Message* m);

  // Teach may take long (pixels, the tracker, the config file), so the
  // service answers through `done`, from any thread. The answer hops back to
  // the io thread through the ReplyChannel and finds this session by a weak
  // reference: a client that left meanwhile gets nothing.
  void StartTeach(const v1::Query& q);

  void FinishTeach(uint64_t request_id, Result<TeachResult> r);

  // The swap barrier (server/net/swap_barrier.h) holds the reply until the
  // group releases or the deadline passes; a refused report is answered at
  // once with the error. The answer finds this session by a weak reference.
  void StartSwapBarrier(const v1::Query& q);

  void FinishSwapBarrier(uint64_t request_id, const SwapBarrierResult& r);

  // ---- access control (server/net/access.h; session_requests.cc) ----

  static constexpr int kMaxAuthFailures = 5;  // wrong tokens per session before it is closed

  static bool NeedsControl(const v1::Query& q);

  // True at most once a minute per peer address (`limiter` is one of the
  // core's "once per peer" budgets).
  bool FirstFromPeer(LogRateLimiter* limiter) const;

  // Answers Query.authenticate, and refuses queries the session's role may
  // not make. False: the query is the usual handlers' to answer.
  bool AnswerAccess(const v1::Query& q);

  // ---- subscription options (subscription_fanout.cc) ----

  // Subscribe: takes its options (a bad one is fatal, naming the field).
  // False when the session failed.
  bool ApplySubscription(const v1::Subscribe& s);

  // by_id: the ids of what the service lists now, then this subscriber's
  // first descriptions (everyone's, when the set grew).
  void SendDescriptionsOnSubscribe();

  void ArmRateTimer(int64_t now_ns);

  void OnRateTimer(const boost::system::error_code& ec);

  // ---- the UDP stream (udp_stream.cc) ----

  // Numbers the frame for this subscriber (stream_seq) and sends it: as a
  // datagram while UdpLive(), else over TCP.
  void SendFrame(const std::string& payload);

  // At Hello: this session's random nonce, registered with the server, and
  // the Hello's UDP fields. Without a UDP socket or a nonce (getrandom
  // failed), udp_available stays false and Subscribe.udp_port means TCP.
  void StartUdp(v1::Hello* hello);

  // Datagrams go out only while the client asked for them (udp_port), its
  // endpoint is proven and renewed within udp_lease_ms, and its TCP side
  // still reads (no write waiting for room: a client that stopped reading
  // gets TCP frames, which its bounded queue drops, until write_timeout_ms
  // closes it; each such stall counts once in udp_stopped_stalled).
  bool UdpLive(Clock::time_point now);

  // Forgets the proven endpoint (a handshake proves one again); counts in
  // `counter`, the reason's.
  void StopUdp(const std::string& why, std::atomic<uint64_t>* counter);

  // Datagram budget (frames and acks): udp_max_datagrams_per_s, in bursts
  // of up to a tenth of a second's worth.
  double UdpBurst() const { return std::max(1.0, core_->options.udp_max_datagrams_per_s / 10); }
  bool TakeUdpToken(Clock::time_point now);

  ServerCore* core_;
  tcp::socket socket_;
  asio::steady_timer linger_;
  asio::steady_timer watchdog_;
  FrameDecoder decoder_;
  std::string peer_;
  std::string peer_address_;  // without the port: what "once per peer" counts
  Role role_ = Role::kNone;   // kControl without tokens; else set by Authenticate
  int auth_failures_ = 0;     // wrong tokens in this session
  std::string client_name_;   // LogEscape'd: only ever logged
  std::string fail_reason_;
  std::array<char, kReadChunkBytes> read_buf_;
  std::deque<Out> queue_;
  size_t queued_frames_ = 0;
  std::vector<Buffer> writing_;  // keeps the in-flight buffers alive
  std::vector<asio::const_buffer> buffers_;
  std::vector<iovec> iov_;  // buffers_ for the fast path's sendmsg
  uint64_t dropped_ = 0;
  size_t pending_replies_ = 0;  // Teach calls and swap barriers not yet answered
  size_t written_ = 0;          // bytes of the write in flight already sent
  // Deadlines (empty: none) and when the watchdog timer fires (empty: idle).
  std::optional<Clock::time_point> hello_deadline_, write_deadline_, idle_deadline_;
  std::optional<Clock::time_point> watchdog_at_;
  // Subscription options and their state.
  SubscriptionOptions sub_;
  RateGate gate_;
  ObjectFilter filter_;                      // prepared from sub_ once, at Subscribe
  std::shared_ptr<FrameEncodings> pending_;  // newest frame waiting for its rate slot
  asio::steady_timer rate_timer_;
  bool rate_timer_armed_ = false;
  uint64_t stream_seq_ = 0;  // frames sent to this subscriber
  // The UDP stream: this session's nonce (empty: no UDP) and the bytes
  // built from it; the proven endpoint (set by a handshake, cleared by
  // StopUdp) and when it was last renewed; the TCP peer's and our address;
  // the datagram budget (tokens, refilled at udp_max_datagrams_per_s).
  std::string udp_nonce_, udp_nonce_tail_, udp_handshake_;
  std::optional<udp::endpoint> udp_to_;
  Clock::time_point udp_renewed_;
  asio::ip::address peer_ip_, local_ip_;
  double udp_tokens_ = 0;
  Clock::time_point udp_tokens_at_;
  bool udp_rate_logged_ = false;
  bool udp_foreign_logged_ = false;
  bool udp_stalled_ = false;  // UdpLive saw the TCP writes waiting (counted once)
  bool counted_ = false;
  bool subscribed_ = false;
  bool read_in_flight_ = false;
  bool read_paused_ = false;
  bool write_in_flight_ = false;
  bool failing_ = false;
  bool shut_send_ = false;
  bool closed_ = false;
};

}  // namespace cvbar::net_internal
