// Inside PoseServer (module server/net, target cvbar_net; not part of its
// public surface, pose_server.h): the server state its sessions share,
// ServerCore, and what that needs -- the tracker -> io thread handoff queues
// (Handoff), the channel that brings a PoseService's late answers back to
// the io thread (ReplyChannel), limits, and small error and address helpers.
//
// The pieces live in:
//   pose_server.cc          the server: options, Start/Stop, the acceptor and
//                           io thread, Publish/PublishWorld, ServerCore::Encode
//   session.h, session.cc   one connection: its write queue, reading,
//                           deadlines and teardown (PoseSession)
//   session_requests.cc     a session's messages: Subscribe and Query
//                           dispatch, access control (tokens), Teach
//   subscription_fanout.cc  published frames and world snapshots to the
//                           subscribers: rate gate, encodings, descriptions
//   udp_stream.cc           the UDP stream: handshakes, leases, datagrams
//   swap_barrier.cc         the frame lock's swap barriers (SwapBarriers)
// Everything here runs on the io thread unless a comment says otherwise.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

// After <utility>: Asio's awaitable.hpp uses std::exchange unincluded.
#include <boost/asio.hpp>

#include "proto/cvbar.pb.h"
#include "server/base/log.h"
#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/net/access.h"
#include "server/net/pose_server.h"
#include "server/net/pose_service.h"
#include "server/net/send_pool.h"
#include "server/net/subscription.h"
#include "server/net/swap_barrier.h"
#include "server/net/udp_sender.h"

namespace cvbar::net_internal {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using udp = asio::ip::udp;
using Buffer = std::shared_ptr<const std::string>;
using Clock = std::chrono::steady_clock;

// Published frames waiting for the io thread (ServerCore::published): at
// least this many, and at least max_queued_frames (a burst one client could
// queue arrives whole); more are dropped, oldest first, so a slow io thread
// costs frames, never memory.
constexpr size_t kMinPublishedQueued = 64;
// Lines a peer address can cause (connects, subscribes, errors): a burst,
// then one a second (ServerCore::peer_log); "once per peer" warnings
// (wrong tokens, refusals): one a minute per peer address.
constexpr int kPeerLogBurst = 20;
constexpr int64_t kPeerLogIntervalNs = 1'000'000'000;
constexpr int64_t kOncePerPeerIntervalNs = 60'000'000'000;

// "Address already in use" -> "address already in use".
std::string ErrorText(const boost::system::error_code& ec);
// "127.0.0.1:7700", "[::1]:7700".
std::string EndpointText(const tcp::endpoint& ep);

// Hands items from any thread (the tracker's) to the io thread: at most
// `capacity` wait, the oldest dropped first (counted in *dropped), so a slow
// io thread costs items, never memory; one drain handler is posted at a time.
// Published frames wait in one (ServerCore::published), world snapshots in
// another of capacity 1 (only the newest matters).
template <typename T>
class Handoff {
 public:
  Handoff(size_t capacity, std::atomic<uint64_t>* dropped)
      : capacity_(capacity), dropped_(dropped) {}
  // Adds `item`; true when the caller must post a drain (none is pending).
  bool Push(T item) {
    std::lock_guard<std::mutex> lock(mu_);
    if (items_.size() >= capacity_) {  // the io thread is behind: latest wins
      items_.pop_front();
      ++*dropped_;
    }
    items_.push_back(std::move(item));
    return !std::exchange(drain_posted_, true);
  }
  // The drain handler: everything waiting, oldest first.
  std::deque<T> Take() {
    std::deque<T> out;
    std::lock_guard<std::mutex> lock(mu_);
    out.swap(items_);
    drain_posted_ = false;
    return out;
  }
  void Clear() { (void)Take(); }  // items of a previous run (Start)

 private:
  const size_t capacity_;
  std::atomic<uint64_t>* dropped_;
  std::mutex mu_;
  std::deque<T> items_;
  bool drain_posted_ = false;
};

// Lets a PoseService answer (Teach) from any thread, later: the answer is
// posted onto the io thread while the server exists, and dropped afterwards.
// Shared by the server and every pending callback.
struct ReplyChannel {
  std::mutex mu;
  asio::io_context* io = nullptr;  // null once the server is destroyed

  template <typename F>
  void Post(F&& f) {
    std::lock_guard<std::mutex> lock(mu);
    if (io) asio::post(*io, std::forward<F>(f));
  }
  void Close() {
    std::lock_guard<std::mutex> lock(mu);
    io = nullptr;
  }
};

class PoseSession;

// Server state shared by the sessions (PoseServer::Impl is this).
struct ServerCore {
  PoseService* service;
  PoseServer::Options options;
  asio::io_context io;
  tcp::acceptor acceptor{io};
  asio::steady_timer accept_retry{io};
  std::thread thread;
  std::atomic<bool> running{false};
  std::atomic<int> bound_port{0};
  std::atomic<size_t> clients{0};      // sessions in good standing
  std::atomic<size_t> subscribers{0};  // subscribed sessions in good standing
  std::atomic<uint64_t> dropped{0};
  std::atomic<uint64_t> timed_out{0};  // sessions closed by a deadline
  std::atomic<uint64_t> rejected{0};   // server full, broken framing
  std::atomic<int64_t> oversize_warned_ns{0};
  std::atomic<uint64_t> rate_limited{0};   // frames replaced by a newer one (max_rate_hz)
  std::atomic<uint64_t> udp_datagrams{0};  // PoseFrames sent as datagrams
  // Tracker -> io thread: Publish's frames (at most
  // max(kMinPublishedQueued, max_queued_frames)) and PublishWorld's snapshots
  // (only the newest); overflow drops the oldest (counted).
  std::atomic<uint64_t> publish_dropped{0};
  std::atomic<uint64_t> world_dropped{0};
  Handoff<std::shared_ptr<FrameEncodings>> published{
      std::max(kMinPublishedQueued, options.max_queued_frames), &publish_dropped};
  Handoff<Buffer> published_world{1, &world_dropped};
  // The UDP stream's counters (ServerStats::udp_*).
  std::atomic<uint64_t> udp_handshakes{0}, udp_handshakes_refused{0};
  std::atomic<uint64_t> udp_stopped_unreachable{0}, udp_stopped_lease{0}, udp_stopped_stalled{0};
  std::shared_ptr<ReplyChannel> replies = std::make_shared<ReplyChannel>();
  // Access control: tokens set by Start() before the io thread runs (empty:
  // none, everyone is control); the counters.
  std::optional<TokenTable> tokens;
  std::atomic<uint64_t> auth_failures{0};
  std::atomic<uint64_t> permission_denied{0};
  // Log budgets per peer address (io thread only; bounded tables).
  LogRateLimiter peer_log{kPeerLogBurst, kPeerLogIntervalNs};
  LogRateLimiter auth_logged{1, kOncePerPeerIntervalNs}, denied_logged{1, kOncePerPeerIntervalNs};
  // io thread only:
  std::set<std::shared_ptr<PoseSession>> sessions;
  Buffer last_world;
  std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;
  // Subscription options (io thread only): the run's object ids and the UDP
  // socket of the by-datagram subscribers.
  ObjectIds object_ids;
  UdpSender udp{io, options.max_frame_bytes};
  // The UDP stream: each session's nonce (Hello.udp_nonce) -> the session
  // (io thread only; a session leaves it in Close()).
  std::map<std::string, PoseSession*> udp_sessions;
  // Fan-out (io thread only): while DeliverFrame offers a frame, sessions
  // add their sends to `batch` instead of sending; the pool sends them.
  SendPool send_pool{options.send_threads};
  bool batching = false;
  std::vector<std::shared_ptr<PoseSession>> batch;
  std::vector<SendJob> batch_jobs;
  int64_t udp_oversize_warned_ns = 0;
  // The frame lock's swap barriers (io thread only; a session leaves them in
  // Fail() and Close()).
  SwapBarriers barriers{io};

  ServerCore(PoseService* s, PoseServer::Options o) : service(s), options(std::move(o)) {
    replies->io = &io;
  }
  ~ServerCore() { replies->Close(); }
  ServerStats CurrentStats() const {
    ServerStats st{clients.load(), dropped.load(), timed_out.load(), rejected.load()};
    st.frames_rate_limited = rate_limited.load();
    st.udp_datagrams = udp_datagrams.load();
    st.auth_failures = auth_failures.load();
    st.permission_denied = permission_denied.load();
    st.publish_dropped = publish_dropped.load();
    st.world_dropped = world_dropped.load();
    st.udp_handshakes = udp_handshakes.load();
    st.udp_handshakes_refused = udp_handshakes_refused.load();
    st.udp_stopped_unreachable = udp_stopped_unreachable.load();
    st.udp_stopped_lease = udp_stopped_lease.load();
    st.udp_stopped_stalled = udp_stopped_stalled.load();
    return st;
  }
  // Subscriptions (subscription_fanout.cc): one published frame to every
  // subscriber; descriptions.
  void DeliverFrame(const std::shared_ptr<FrameEncodings>& encodings);
  void DrainPublished();
  void DrainPublishedWorld();
  void BroadcastDescriptions();
  Buffer DescriptionsMessage();
  // The UDP socket (Options::udp_port; udp_stream.cc); its handshakes and
  // ICMP errors.
  Status OpenUdp(const asio::ip::address& address);
  void OnUdpHandshake(const std::string& nonce, const udp::endpoint& from);
  void OnUdpUnreachable(const udp::endpoint& to, int error);
  // The server (pose_server.cc): the io thread's loop, the acceptor,
  // teardown (phase 1), and a Message as one frame (null, with a warning,
  // over max_frame_bytes).
  void Run();
  void DoAccept();
  void DoStop();
  Buffer Encode(const v1::Message& m) const;
};

}  // namespace cvbar::net_internal
