#include "server/net/pose_server.h"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/random.h>
#include <sys/socket.h>

#include <array>
#include <atomic>
#include <boost/asio.hpp>
#include <cctype>
#include <chrono>
#include <deque>
#include <exception>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <utility>
#include <vector>

#include "proto/convert.h"
#include "proto/datagram.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/access.h"
#include "server/net/send_pool.h"
#include "server/net/subscription.h"
#include "server/net/udp_sender.h"

namespace cvbar {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using udp = asio::ip::udp;
using Buffer = std::shared_ptr<const std::string>;
using Clock = std::chrono::steady_clock;

// A client with this many replies (or other control messages) queued is not
// read from until it drains them.
constexpr size_t kMaxQueuedControl = 32;
constexpr size_t kReadChunkBytes = 16 * 1024;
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
std::string ErrorText(const boost::system::error_code& ec) {
  std::string s = ec.message();
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string EndpointText(const tcp::endpoint& ep) {
  const std::string addr = ep.address().to_string();
  const std::string host = ep.address().is_v6() ? "[" + addr + "]" : addr;
  return host + ":" + std::to_string(ep.port());
}

Status DeadlineExceeded(std::string m) {
  return Status(StatusCode::kDeadlineExceeded, std::move(m));
}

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
  // Subscriptions: one published frame to every subscriber; descriptions.
  void DeliverFrame(const std::shared_ptr<FrameEncodings>& encodings);
  void DrainPublished();
  void DrainPublishedWorld();
  void BroadcastDescriptions();
  Buffer DescriptionsMessage();
  // The UDP socket (Options::udp_port); its handshakes and ICMP errors.
  Status OpenUdp(const asio::ip::address& address);
  void OnUdpHandshake(const std::string& nonce, const udp::endpoint& from);
  void OnUdpUnreachable(const udp::endpoint& to, int error);
  void Run();
  void DoAccept();
  void DoStop();
  Buffer Encode(const v1::Message& m) const;
};

// One client connection. Lives in Impl::sessions and in the handlers it has
// in flight; every member is touched on the io thread only.
class PoseSession : public std::enable_shared_from_this<PoseSession> {
  friend struct ServerCore;  // the fan-out's batch: PendingSend, FinishSend

 public:
  PoseSession(ServerCore* core, tcp::socket socket)
      : core_(core),
        socket_(std::move(socket)),
        linger_(core->io),
        watchdog_(core->io),
        decoder_(FrameDecoder::Options{core->options.max_frame_bytes}),
        rate_timer_(core->io) {
    const PoseServer::Options& o = core->options;
    boost::system::error_code ec;
    const tcp::endpoint ep = socket_.remote_endpoint(ec);
    peer_ = ec ? std::string("?") : EndpointText(ep);
    peer_address_ = ec ? std::string("?") : ep.address().to_string();
    role_ = core->tokens ? Role::kNone : Role::kControl;
    socket_.set_option(tcp::no_delay(true), ec);
    if (o.send_buffer_bytes > 0)
      socket_.set_option(asio::socket_base::send_buffer_size(o.send_buffer_bytes), ec);
    if (o.keepalive_idle_s > 0) {
      socket_.set_option(asio::socket_base::keep_alive(true), ec);
      const int fd = socket_.native_handle();
      const bool ok =
          !ec &&
          ::setsockopt(fd, IPPROTO_TCP, TCP_KEEPIDLE, &o.keepalive_idle_s, sizeof(int)) == 0 &&
          ::setsockopt(fd, IPPROTO_TCP, TCP_KEEPINTVL, &o.keepalive_interval_s, sizeof(int)) == 0 &&
          ::setsockopt(fd, IPPROTO_TCP, TCP_KEEPCNT, &o.keepalive_count, sizeof(int)) == 0;
      if (!ok) CVBAR_LOG(kWarn, "net", "client %s: could not set TCP keepalive", peer_.c_str());
    }
  }

  // Registers, sends Hello, arms the hello (and idle) deadline and starts
  // reading.
  void Start() {
    const PoseServer::Options& o = core_->options;
    const Clock::time_point now = Clock::now();
    hello_deadline_ = now + std::chrono::milliseconds(o.hello_timeout_ms);
    if (o.idle_timeout_ms > 0) idle_deadline_ = now + std::chrono::milliseconds(o.idle_timeout_ms);
    ArmWatchdog();
    counted_ = true;
    const size_t n = ++core_->clients;
    if (MayLog())
      CVBAR_LOG(kInfo, "net", "client %s connected (%zu client%s)", peer_.c_str(), n,
                n == 1 ? "" : "s");
    v1::Message hello;
    try {
      ToProto(core_->service->Info(), hello.mutable_hello());
    } catch (const std::exception& e) {
      CVBAR_LOG(kError, "net", "PoseService::Info threw: %s", e.what());
    }
    if (hello.hello().protocol_version() == 0)
      hello.mutable_hello()->set_protocol_version(kProtocolVersion);
    hello.mutable_hello()->set_auth_required(core_->tokens.has_value());
    StartUdp(hello.mutable_hello());
    hello.mutable_hello()->set_server_time_ns(MonotonicNowNs());  // last: nearest the send
    EnqueueControl(core_->Encode(hello));
    ProcessInput();
  }

  // Sends only an Error (e.g. the server is full), then closes.
  void Reject(const Status& why) {
    if (MayLog())
      CVBAR_LOG(kWarn, "net", "client %s rejected: %s", peer_.c_str(), why.ToString().c_str());
    ++core_->rejected;
    Fail(why);
  }

  bool subscribed() const { return subscribed_ && !failing_ && !closed_; }

  void EnqueueFrame(const Buffer& frame) {
    if (failing_ || closed_) return;
    if (queued_frames_ >= core_->options.max_queued_frames) {
      for (auto it = queue_.begin(); it != queue_.end(); ++it) {
        if (it->kind == Kind::kFrame) {
          queue_.erase(it);
          --queued_frames_;
          break;
        }
      }
      ++core_->dropped;
      if (dropped_++ == 0)
        CVBAR_LOG(kWarn, "net", "client %s%s reads too slowly: dropping its oldest frames",
                  peer_.c_str(), NameSuffix().c_str());
    }
    queue_.push_back({Kind::kFrame, frame});
    ++queued_frames_;
    MaybeWrite();
  }

  const SubscriptionOptions& subscription() const { return sub_; }
  const ObjectFilter& filter() const { return filter_; }

  // One published frame: rate gate first (latest wins: a frame whose slot
  // has not come is only kept, not encoded), then TCP queue or datagram.
  void OfferFrame(const std::shared_ptr<FrameEncodings>& encodings, int64_t now_ns) {
    if (failing_ || closed_) return;
    if (pending_) {  // superseded before its slot came
      pending_.reset();
      ++core_->rate_limited;
    }
    if (!gate_.Admit(now_ns)) {
      pending_ = encodings;
      ArmRateTimer(now_ns);
      return;
    }
    if (SharedBytes payload = encodings->For(filter_, core_->object_ids)) SendFrame(*payload);
  }

  // Descriptions replace an older unsent copy (only the newest matters).
  void EnqueueDescriptions(const Buffer& b) {
    if (failing_ || closed_ || !b) return;
    for (auto it = queue_.begin(); it != queue_.end(); ++it) {
      if (it->kind == Kind::kDescriptions) {
        queue_.erase(it);
        break;
      }
    }
    queue_.push_back({Kind::kDescriptions, b});
    MaybeWrite();
  }

  void EnqueueWorld(const Buffer& world) {
    if (failing_ || closed_) return;
    for (auto it = queue_.begin(); it != queue_.end(); ++it) {
      if (it->kind == Kind::kWorld) {
        queue_.erase(it);
        break;
      }
    }
    queue_.push_back({Kind::kWorld, world});
    MaybeWrite();
  }

  // ---- the UDP stream (proto/datagram.h, proto/README.md) ----

  // A UdpHandshake carrying this session's nonce came from `from`: it is
  // taken once authenticated, and only from the TCP peer's own address
  // (false: refused; another address is logged once).
  bool MayTakeUdpHandshake(const udp::endpoint& from) {
    if (closed_ || failing_ || role_ == Role::kNone) return false;
    if (from.address() != peer_ip_) {
      if (!udp_foreign_logged_ && MayLog())
        CVBAR_LOG(kWarn, "net", "client %s%s: ignoring its UDP handshake from another address (%s)",
                  peer_.c_str(), NameSuffix().c_str(), from.address().to_string().c_str());
      udp_foreign_logged_ = true;
      return false;
    }
    return true;
  }

  // After MayTakeUdpHandshake: that endpoint is where datagrams go (renewed
  // now); the handshake is answered with the same datagram, within the
  // datagram budget.
  void TakeUdpHandshake(const udp::endpoint& from) {
    const Clock::time_point now = Clock::now();
    const bool fresh = !udp_to_ || *udp_to_ != from;
    udp_to_ = from;
    udp_renewed_ = now;
    if (TakeUdpToken(now)) core_->udp.Send(from, local_ip_, udp_handshake_);
    if (fresh && MayLog())
      CVBAR_LOG(kInfo, "net", "client %s%s: UDP stream to port %u", peer_.c_str(),
                NameSuffix().c_str(), static_cast<unsigned>(from.port()));
  }

  // ICMP says `to` is unreachable: if it is this session's endpoint, stop.
  void OnUdpUnreachable(const udp::endpoint& to, int error) {
    if (udp_to_ && *udp_to_ == to)
      StopUdp(ErrorText(boost::system::error_code(error, boost::system::system_category())),
              &core_->udp_stopped_unreachable);
  }

  // Closes the socket now; the session leaves the server.
  void Close(const std::string& reason) {
    if (closed_) return;
    closed_ = true;
    Uncount();
    boost::system::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    linger_.cancel();
    watchdog_.cancel();
    rate_timer_.cancel();
    pending_.reset();
    queue_.clear();
    udp_to_.reset();
    if (auto it = core_->udp_sessions.find(udp_nonce_);
        it != core_->udp_sessions.end() && it->second == this)
      core_->udp_sessions.erase(it);
    auto self = shared_from_this();
    core_->sessions.erase(self);
    const size_t n = core_->clients.load();
    if (MayLog())
      CVBAR_LOG(kInfo, "net", "client %s%s disconnected: %s (%zu client%s)%s", peer_.c_str(),
                NameSuffix().c_str(), reason.c_str(), n, n == 1 ? "" : "s",
                dropped_ ? (", " + std::to_string(dropped_) + " frames dropped").c_str() : "");
  }

 private:
  enum class Kind { kControl, kFrame, kWorld, kDescriptions };
  struct Out {
    Kind kind;
    Buffer data;
  };

  std::string NameSuffix() const { return client_name_.empty() ? "" : " ('" + client_name_ + "')"; }

  // The per-peer log budget (ServerCore::peer_log) for a line this session
  // causes: false means drop the line. The first line after a drop says how
  // many were dropped.
  bool MayLog() {
    uint64_t withheld = 0;
    if (!core_->peer_log.Allow(peer_address_, MonotonicNowNs(), &withheld)) return false;
    if (withheld > 0)
      CVBAR_LOG(kWarn, "net", "client %s: %llu log lines about %s withheld (rate limit)",
                peer_.c_str(), static_cast<unsigned long long>(withheld), peer_address_.c_str());
    return true;
  }

  void Uncount() {
    if (!counted_) return;
    counted_ = false;
    --core_->clients;
    if (subscribed_) --core_->subscribers;
  }

  // Replies queued or still being computed (Teach): reading pauses at
  // kMaxQueuedControl.
  size_t queued_control() const { return queue_.size() - queued_frames_ + pending_replies_; }

  void MaybeResumeReading() {
    if (read_paused_ && queued_control() < kMaxQueuedControl) {
      read_paused_ = false;
      ProcessInput();
    }
  }

  // ---- deadlines: one timer per session, armed for the earliest one ----

  // (Re)arms the watchdog when the earliest deadline is earlier than the one
  // it waits for. Deadlines that move later need no re-arm: the watchdog
  // wakes, finds nothing due and sleeps until the new earliest.
  void ArmWatchdog() {
    if (closed_) return;
    std::optional<Clock::time_point> next;
    for (const auto* d : {&hello_deadline_, &write_deadline_, &idle_deadline_})
      if (*d && (!next || **d < *next)) next = **d;
    if (!next || (watchdog_at_ && *watchdog_at_ <= *next)) return;
    watchdog_at_ = *next;
    watchdog_.expires_at(*next);  // cancels the previous wait
    watchdog_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
      if (!ec) self->OnWatchdog();
    });
  }

  void OnWatchdog() {
    watchdog_at_.reset();
    if (closed_) return;
    const PoseServer::Options& o = core_->options;
    const Clock::time_point now = Clock::now();
    if (write_deadline_ && *write_deadline_ <= now) {
      // The peer does not read (or vanished): an Error could not get out.
      if (!failing_) CountTimeout();
      if (MayLog())
        CVBAR_LOG(kWarn, "net", "client %s%s: no write progress for %d ms; disconnecting",
                  peer_.c_str(), NameSuffix().c_str(), o.write_timeout_ms);
      Close("write stalled for " + std::to_string(o.write_timeout_ms) + " ms");
      return;
    }
    if (hello_deadline_ && *hello_deadline_ <= now) {
      TimeOut(DeadlineExceeded("no message within hello_timeout_ms (" +
                               std::to_string(o.hello_timeout_ms) + " ms) of connecting"));
    } else if (idle_deadline_ && *idle_deadline_ <= now) {
      TimeOut(DeadlineExceeded("nothing received within idle_timeout_ms (" +
                               std::to_string(o.idle_timeout_ms) + " ms)"));
    }
    ArmWatchdog();
  }

  void CountTimeout() { ++core_->timed_out; }

  // At Hello: this session's random nonce, registered with the server, and
  // the Hello's UDP fields. Without a UDP socket or a nonce (getrandom
  // failed), udp_available stays false and Subscribe.udp_port means TCP.
  void StartUdp(v1::Hello* hello) {
    boost::system::error_code ec;
    peer_ip_ = socket_.remote_endpoint(ec).address();
    local_ip_ = socket_.local_endpoint(ec).address();
    udp_tokens_ = UdpBurst();
    udp_tokens_at_ = Clock::now();
    if (!core_->udp.is_open()) return;
    std::string nonce(kUdpNonceBytes, '\0');
    for (size_t got = 0; got < nonce.size();) {
      const ssize_t n = ::getrandom(nonce.data() + got, nonce.size() - got, 0);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return;
      got += static_cast<size_t>(n);
    }
    if (!core_->udp_sessions.emplace(nonce, this).second) return;  // 2^-128: no UDP then
    udp_nonce_ = nonce;
    udp_nonce_tail_ = UdpNonceTail(nonce);
    udp_handshake_ = UdpHandshakeDatagram(nonce);
    hello->set_udp_available(true);
    hello->set_udp_port(static_cast<uint32_t>(core_->udp.port()));
    hello->set_udp_nonce(nonce);
    hello->set_udp_lease_ms(static_cast<uint32_t>(core_->options.udp_lease_ms));
  }

  // Datagrams go out only while the client asked for them (udp_port), its
  // endpoint is proven and renewed within udp_lease_ms, and its TCP side
  // still reads (no write waiting for room: a client that stopped reading
  // gets TCP frames, which its bounded queue drops, until write_timeout_ms
  // closes it; each such stall counts once in udp_stopped_stalled).
  bool UdpLive(Clock::time_point now) {
    if (sub_.udp_port == 0 || !udp_to_) return false;
    if (now - udp_renewed_ > std::chrono::milliseconds(core_->options.udp_lease_ms)) {
      StopUdp("no UDP handshake within udp_lease_ms (" +
                  std::to_string(core_->options.udp_lease_ms) + " ms)",
              &core_->udp_stopped_lease);
      return false;
    }
    if (write_deadline_) {
      if (!std::exchange(udp_stalled_, true)) ++core_->udp_stopped_stalled;
      return false;
    }
    udp_stalled_ = false;
    return true;
  }

  // Forgets the proven endpoint (a handshake proves one again); counts in
  // `counter`, the reason's.
  void StopUdp(const std::string& why, std::atomic<uint64_t>* counter) {
    if (!udp_to_) return;
    ++*counter;
    if (MayLog())
      CVBAR_LOG(kInfo, "net", "client %s%s: UDP stream to port %u stopped (%s); frames go over TCP",
                peer_.c_str(), NameSuffix().c_str(), static_cast<unsigned>(udp_to_->port()),
                why.c_str());
    udp_to_.reset();
  }

  // Datagram budget (frames and acks): udp_max_datagrams_per_s, in bursts
  // of up to a tenth of a second's worth.
  double UdpBurst() const { return std::max(1.0, core_->options.udp_max_datagrams_per_s / 10); }
  bool TakeUdpToken(Clock::time_point now) {
    const double dt = std::chrono::duration<double>(now - udp_tokens_at_).count();
    udp_tokens_ = std::min(UdpBurst(), udp_tokens_ + dt * core_->options.udp_max_datagrams_per_s);
    udp_tokens_at_ = now;
    if (udp_tokens_ < 1) return false;
    udp_tokens_ -= 1;
    return true;
  }

  // A silent client: one Error, then the usual half-close and linger.
  void TimeOut(const Status& why) {
    if (MayLog())
      CVBAR_LOG(kWarn, "net", "client %s%s: %s; disconnecting", peer_.c_str(), NameSuffix().c_str(),
                why.message().c_str());
    CountTimeout();
    Fail(why);
  }

  // Subscribe: takes its options (a bad one is fatal, naming the field).
  // False when the session failed.
  bool ApplySubscription(const v1::Subscribe& s) {
    SubscriptionOptions o = SubscriptionOptions::FromProto(s);
    if (Status st = o.Check(); !st.ok()) {
      if (MayLog())
        CVBAR_LOG(kWarn, "net", "client %s: %s; disconnecting", peer_.c_str(),
                  st.ToString().c_str());
      ++core_->rejected;
      Fail(st);
      return false;
    }
    if (o.udp_port == 0) udp_to_.reset();  // back to TCP; else a proven endpoint stays
    sub_ = std::move(o);
    filter_ = ObjectFilter(sub_);
    gate_ = RateGate(sub_.max_rate_hz);
    pending_.reset();
    return true;
  }

  // by_id: the ids of what the service lists now, then this subscriber's
  // first descriptions (everyone's, when the set grew).
  void SendDescriptionsOnSubscribe() {
    std::vector<std::string> names;
    try {
      for (const ObjectInfo& o : core_->service->ListObjects()) names.push_back(o.name);
    } catch (...) {
    }
    if (core_->object_ids.Register(names))
      core_->BroadcastDescriptions();
    else
      EnqueueDescriptions(core_->DescriptionsMessage());
  }

  void ArmRateTimer(int64_t now_ns) {
    if (rate_timer_armed_) return;
    rate_timer_armed_ = true;
    rate_timer_.expires_after(std::chrono::nanoseconds(gate_.next_slot_ns() - now_ns));
    rate_timer_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
      self->OnRateTimer(ec);
    });
  }

  void OnRateTimer(const boost::system::error_code& ec) {
    rate_timer_armed_ = false;
    if (ec || closed_ || failing_ || !pending_) return;
    const int64_t now = MonotonicNowNs();
    if (!gate_.Admit(now)) {
      ArmRateTimer(now);
      return;
    }
    std::shared_ptr<FrameEncodings> frame = std::move(pending_);
    pending_.reset();
    if (SharedBytes payload = frame->For(filter_, core_->object_ids)) SendFrame(*payload);
  }

  // Numbers the frame for this subscriber (stream_seq) and sends it: as a
  // datagram while UdpLive(), else over TCP.
  void SendFrame(const std::string& payload) {
    const std::string tail = StreamSeqTail(++stream_seq_);
    const Clock::time_point now = Clock::now();
    if (!UdpLive(now)) {
      EnqueueFrame(std::make_shared<const std::string>(FrameWithTail(payload, tail)));
      return;
    }
    if (!TakeUdpToken(now)) {  // over udp_max_datagrams_per_s: a gap in stream_seq
      ++core_->dropped;
      if (!udp_rate_logged_ && MayLog())
        CVBAR_LOG(kWarn, "net", "client %s%s: over %g datagrams/s; dropping datagrams",
                  peer_.c_str(), NameSuffix().c_str(), core_->options.udp_max_datagrams_per_s);
      udp_rate_logged_ = true;
      return;
    }
    std::string datagram;
    datagram.reserve(payload.size() + tail.size() + udp_nonce_tail_.size());
    datagram.append(payload).append(tail).append(udp_nonce_tail_);
    const uint64_t oversize = core_->udp.oversize();
    if (core_->udp.Send(*udp_to_, local_ip_, datagram)) {
      ++core_->udp_datagrams;
      return;
    }
    ++core_->dropped;  // the receiver sees the gap in stream_seq
    const int64_t now_ns = MonotonicNowNs();
    if (core_->udp.oversize() > oversize &&
        now_ns - core_->udp_oversize_warned_ns > 1'000'000'000) {
      core_->udp_oversize_warned_ns = now_ns;
      CVBAR_LOG(kWarn, "net", "client %s%s: PoseFrame of %zu bytes is too large for a datagram",
                peer_.c_str(), NameSuffix().c_str(), datagram.size());
    }
  }

  void EnqueueControl(const Buffer& b) {
    if (failing_ || closed_ || !b) return;
    queue_.push_back({Kind::kControl, b});
    MaybeWrite();
  }

  // Protocol error (or rejection): the queue is replaced by one Error, the
  // write side is shut once it is sent, and the socket is drained (so the
  // peer sees the Error instead of a reset) until EOF or linger_ms.
  void Fail(const Status& why) {
    if (failing_ || closed_) return;
    failing_ = true;
    fail_reason_ = "after error: " + why.ToString();
    hello_deadline_.reset();  // linger_ms bounds the rest; write_deadline_ stays
    idle_deadline_.reset();
    Uncount();
    queue_.clear();
    queued_frames_ = 0;
    v1::Message m;
    ToProto(why, m.mutable_error());
    if (Buffer b = core_->Encode(m)) queue_.push_back({Kind::kControl, b});
    linger_.expires_after(std::chrono::milliseconds(core_->options.linger_ms));
    linger_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
      if (!ec) self->Close(self->fail_reason_ + " (linger time over)");
    });
    MaybeWrite();
    if (!read_in_flight_) DoRead();
  }

  void MaybeWrite() {
    if (closed_ || write_in_flight_) return;
    if (queue_.empty()) {
      if (failing_ && !shut_send_) {
        shut_send_ = true;
        boost::system::error_code ec;
        socket_.shutdown(tcp::socket::shutdown_send, ec);
      }
      return;
    }
    writing_.clear();
    buffers_.clear();
    iov_.clear();
    for (auto& o : queue_) {
      buffers_.emplace_back(o.data->data(), o.data->size());
      iov_.push_back({const_cast<char*>(o.data->data()), o.data->size()});
      writing_.push_back(std::move(o.data));
    }
    queue_.clear();
    queued_frames_ = 0;
    write_in_flight_ = true;
    // Fast path: on a socket whose buffer has room (every live subscriber,
    // nearly always) one non-blocking sendmsg moves the whole queue, with
    // no asynchronous operation to start, complete and dispatch. During a
    // fan-out the send joins the frame's batch (ServerCore::DeliverFrame),
    // which the io thread and the SendPool's helpers share.
    if (core_->batching) {
      core_->batch.push_back(shared_from_this());
      return;
    }
    SendJob job = PendingSend();
    SendPool::Send(job);
    FinishSend(job);
  }

  // The sendmsg of the write MaybeWrite gathered.
  SendJob PendingSend() {
    return {socket_.native_handle(), iov_.data(), static_cast<int>(iov_.size())};
  }

  // After the fast path's sendmsg: done, or the rest asynchronously
  // (EAGAIN, a partial write, or an error: the asynchronous write reports
  // it; closing here would pull the session out of the set the fan-out is
  // walking).
  void FinishSend(const SendJob& job) {
    if (closed_) return;
    if (job.error == 0 && job.sent == asio::buffer_size(buffers_)) {
      write_in_flight_ = false;
      writing_.clear();
      buffers_.clear();
      MaybeWrite();  // what was queued meanwhile, or the shutdown of a failing session
      // Not from here: FinishSend runs inside the input loop and the fan-out.
      if (read_paused_)
        asio::post(core_->io, [self = shared_from_this()] { self->MaybeResumeReading(); });
      return;
    }
    ConsumeFront(job.error == 0 ? job.sent : 0);
    written_ = 0;
    NoteWriteProgress();
    ArmWatchdog();
    // The completion condition sees every partial write: each one that moved
    // bytes pushes the write deadline back.
    asio::async_write(
        socket_, buffers_,
        [this](const boost::system::error_code& ec, size_t n) {
          if (n > written_) {
            written_ = n;
            NoteWriteProgress();
          }
          return asio::transfer_all()(ec, n);
        },
        [self = shared_from_this()](const boost::system::error_code& ec, size_t) {
          self->OnWrite(ec);
        });
  }

  // Drops the first n bytes of buffers_ (already sent by the fast path).
  void ConsumeFront(size_t n) {
    size_t i = 0;
    while (n > 0 && i < buffers_.size()) {
      const size_t take = std::min(n, buffers_[i].size());
      buffers_[i] += take;
      n -= take;
      if (buffers_[i].size() == 0) ++i;
    }
    buffers_.erase(buffers_.begin(), buffers_.begin() + static_cast<std::ptrdiff_t>(i));
  }

  void NoteWriteProgress() {
    write_deadline_ = Clock::now() + std::chrono::milliseconds(core_->options.write_timeout_ms);
  }

  void OnWrite(const boost::system::error_code& ec) {
    write_in_flight_ = false;
    writing_.clear();
    write_deadline_.reset();
    if (closed_) return;
    if (ec) {
      Close("write failed: " + ErrorText(ec));
      return;
    }
    MaybeWrite();
    MaybeResumeReading();
  }

  void DoRead() {
    if (closed_ || read_in_flight_) return;
    read_in_flight_ = true;
    socket_.async_read_some(asio::buffer(read_buf_),
                            [self = shared_from_this()](const boost::system::error_code& ec,
                                                        size_t n) { self->OnRead(ec, n); });
  }

  void OnRead(const boost::system::error_code& ec, size_t n) {
    read_in_flight_ = false;
    if (closed_) return;
    if (ec) {
      if (failing_)
        Close(fail_reason_);
      else if (ec == asio::error::eof)
        Close("end of stream");
      else if (ec == asio::error::operation_aborted)
        Close("cancelled");
      else
        Close(ErrorText(ec));
      return;
    }
    if (failing_) {  // draining: discard
      DoRead();
      return;
    }
    if (core_->options.idle_timeout_ms > 0)
      idle_deadline_ = Clock::now() + std::chrono::milliseconds(core_->options.idle_timeout_ms);
    decoder_.Feed(read_buf_.data(), n);
    ProcessInput();
  }

  // Handles buffered frames until the decoder needs more (then reads) or the
  // control queue is full (then pauses reading until writes drain it).
  void ProcessInput() {
    v1::Message msg;
    while (!closed_ && !failing_) {
      if (queued_control() >= kMaxQueuedControl) {
        read_paused_ = true;
        return;
      }
      Result<bool> got = decoder_.Next(&msg);
      if (!got.ok()) {
        if (MayLog())
          CVBAR_LOG(kWarn, "net", "client %s%s: %s; disconnecting", peer_.c_str(),
                    NameSuffix().c_str(), got.status().ToString().c_str());
        ++core_->rejected;
        Fail(got.status());
        return;
      }
      if (!*got) break;
      Handle(msg);
    }
    if (!closed_ && !failing_) DoRead();
  }

  // The hello deadline is cleared only by what proves a real client: a
  // successful Authenticate (AnswerAccess), or -- once authenticated, or
  // without tokens -- a valid Subscribe or a query of a known kind. An empty
  // frame, an unknown body or a refused query leaves it running.
  void Handle(const v1::Message& msg) {
    if (msg.body_case() == v1::Message::kSubscribe && role_ == Role::kNone) {
      Fail(Status(StatusCode::kUnauthenticated,
                  "subscribe: authenticate first (the server requires a token)"));
      return;
    }
    switch (msg.body_case()) {
      case v1::Message::kSubscribe:
        if (!ApplySubscription(msg.subscribe())) break;
        hello_deadline_.reset();  // the watchdog finds nothing due
        if (!subscribed_) {
          subscribed_ = true;
          ++core_->subscribers;
        }
        client_name_ = LogEscape(sub_.client_name);
        if (MayLog())
          CVBAR_LOG(kInfo, "net", "client %s%s subscribed", peer_.c_str(), NameSuffix().c_str());
        if (core_->last_world) EnqueueWorld(core_->last_world);
        if (sub_.by_id) SendDescriptionsOnSubscribe();
        break;
      case v1::Message::kQuery:
        Answer(msg.query());
        break;
      case v1::Message::kError:
        Close("client sent error: " + LogEscape(FromProto(msg.error()).ToString(), 200));
        break;
      default:
        // Unknown bodies (from a newer peer) and server-to-client messages
        // are ignored: only Queries require an answer.
        CVBAR_LOG(kDebug, "net", "client %s: ignoring message body %d", peer_.c_str(),
                  static_cast<int>(msg.body_case()));
        break;
    }
  }

  void Answer(const v1::Query& q) {
    if (AnswerAccess(q)) return;  // Authenticate, or refused for this session's role
    if (q.kind_case() != v1::Query::KIND_NOT_SET) hello_deadline_.reset();
    v1::Message m;
    v1::Reply* reply = m.mutable_reply();
    reply->set_request_id(q.request_id());
    const int64_t received_ns = MonotonicNowNs();  // ClockSync's t1
    Status status;
    PoseService* svc = core_->service;
    try {
      switch (q.kind_case()) {
        case v1::Query::kGetPose: {
          std::optional<int64_t> at;
          if (q.get_pose().has_at_ns()) at = q.get_pose().at_ns();
          Result<ObjectPose> r = svc->GetPose(q.get_pose().name(), at);
          if (r.ok())
            ToProto(*r, reply->mutable_pose());
          else
            status = r.status();
          break;
        }
        case v1::Query::kListObjects:
          ToProto(svc->ListObjects(), reply->mutable_objects());
          break;
        case v1::Query::kGetStats: {
          DaemonStats stats = svc->GetStats();
          stats.server = core_->CurrentStats();
          ToProto(Stats{FlattenStats(stats)}, reply->mutable_stats());
          break;
        }
        case v1::Query::kGetWorld:
          ToProto(svc->GetWorld(), reply->mutable_world());
          break;
        case v1::Query::kTeach:
          StartTeach(q);  // replies later, from FinishTeach
          return;
        case v1::Query::kClockSync: {
          v1::ClockSyncResult* c = reply->mutable_clock();
          c->set_client_send_ns(q.clock_sync().client_send_ns());
          c->set_server_receive_ns(received_ns);
          break;
        }
        case v1::Query::kAuthenticate:  // answered by AnswerAccess
          break;
        case v1::Query::kSetParameter: {
          const v1::Query::SetParameter& sp = q.set_parameter();
          Result<Parameter> r = svc->SetParameter(sp.key(), sp.value());
          if (r.ok()) {
            CVBAR_LOG(kInfo, "net", "client %s%s set %s = %s", peer_.c_str(), NameSuffix().c_str(),
                      LogEscape(r->key).c_str(), LogEscape(r->value).c_str());
            ToProto(*r, reply->mutable_parameter());
          } else {
            status = r.status();
          }
          break;
        }
        case v1::Query::kListParameters:
          ToProto(svc->ListParameters(), reply->mutable_parameters());
          break;
        case v1::Query::KIND_NOT_SET:
          status = Unimplemented("query kind not supported by this server (protocol version " +
                                 std::to_string(kProtocolVersion) + ")");
          break;
      }
    } catch (const std::exception& e) {
      status = Internal(std::string("pose service failed: ") + e.what());
    } catch (...) {
      status = Internal("pose service failed with an unknown exception");
    }
    if (!status.ok()) ToProto(status, reply->mutable_error());
    if (reply->has_clock()) reply->mutable_clock()->set_server_send_ns(MonotonicNowNs());  // t2
    SendReply(&m);
  }

  // ---- access control (server/net/access.h) ----

  static constexpr int kMaxAuthFailures = 5;  // wrong tokens per session before it is closed

  static bool NeedsControl(const v1::Query& q) {
    return q.kind_case() == v1::Query::kTeach || q.kind_case() == v1::Query::kSetParameter;
  }

  // True at most once a minute per peer address (`limiter` is one of the
  // core's "once per peer" budgets).
  bool FirstFromPeer(LogRateLimiter* limiter) const {
    return limiter->Allow(peer_address_, MonotonicNowNs());
  }

  // Answers Query.authenticate, and refuses queries the session's role may
  // not make. False: the query is the usual handlers' to answer.
  bool AnswerAccess(const v1::Query& q) {
    const bool authenticate = q.kind_case() == v1::Query::kAuthenticate;
    if (!authenticate && role_ != Role::kNone && (role_ == Role::kControl || !NeedsControl(q)))
      return false;
    v1::Message m;
    v1::Reply* reply = m.mutable_reply();
    reply->set_request_id(q.request_id());
    Status status;
    if (authenticate && !core_->tokens) {
      reply->mutable_auth()->set_role(RoleName(role_));  // no tokens: everyone is control
    } else if (authenticate) {
      if (const AccessToken* t = MatchToken(*core_->tokens, q.authenticate().token())) {
        role_ = t->role;
        if (MayLog())
          CVBAR_LOG(kInfo, "net", "client %s authenticated: role %s%s", peer_.c_str(),
                    RoleName(role_), t->name.empty() ? "" : (", token '" + t->name + "'").c_str());
        reply->mutable_auth()->set_role(RoleName(role_));
      } else {
        ++core_->auth_failures;
        ++auth_failures_;
        if (FirstFromPeer(&core_->auth_logged))
          CVBAR_LOG(kWarn, "net",
                    "client %s: wrong token (further failures from %s: once a minute)",
                    peer_.c_str(), peer_address_.c_str());
        status = Status(StatusCode::kUnauthenticated,
                        "authenticate: token not accepted (" + std::to_string(auth_failures_) +
                            " of " + std::to_string(kMaxAuthFailures) + " attempts)");
      }
    } else if (role_ == Role::kNone) {
      status = Status(StatusCode::kUnauthenticated,
                      "authenticate first: the server requires a token (Query.authenticate)");
    } else {
      ++core_->permission_denied;
      const char* what = q.kind_case() == v1::Query::kTeach ? "teach" : "set parameter";
      if (FirstFromPeer(&core_->denied_logged))
        CVBAR_LOG(kWarn, "net",
                  "client %s%s: %s refused to a read token (further refusals to %s: once a minute)",
                  peer_.c_str(), NameSuffix().c_str(), what, peer_address_.c_str());
      status = Status(StatusCode::kPermissionDenied,
                      std::string(what) + ": needs a control token, this session has role read");
    }
    if (auth_failures_ >= kMaxAuthFailures) {
      // The last wrong token is answered by the fatal Error alone.
      Fail(Status(StatusCode::kUnauthenticated,
                  std::to_string(kMaxAuthFailures) + " wrong tokens: closing the connection"));
      return true;
    }
    if (!status.ok()) ToProto(status, reply->mutable_error());
    SendReply(&m);
    // Messages do not buy an unauthenticated client time: it must succeed
    // within hello_timeout_ms of connecting, or it leaves its slot.
    if (role_ != Role::kNone) hello_deadline_.reset();
    return true;
  }

  // Encodes and queues a Reply; one too large for a frame becomes an error.
  void SendReply(v1::Message* m) {
    Buffer b = core_->Encode(*m);
    if (!b) {
      v1::Reply* reply = m->mutable_reply();
      const uint64_t id = reply->request_id();
      reply->Clear();
      reply->set_request_id(id);
      ToProto(ResourceExhausted("reply exceeds the maximum frame size of " +
                                std::to_string(core_->options.max_frame_bytes) + " bytes"),
              reply->mutable_error());
      b = core_->Encode(*m);
    }
    EnqueueControl(b);
  }

  // Teach may take long (pixels, the tracker, the config file), so the
  // service answers through `done`, from any thread. The answer hops back to
  // the io thread through the ReplyChannel and finds this session by a weak
  // reference: a client that left meanwhile gets nothing.
  void StartTeach(const v1::Query& q) {
    ++pending_replies_;
    auto called = std::make_shared<std::atomic<bool>>(false);
    auto done = [channel = core_->replies, weak = weak_from_this(), id = q.request_id(),
                 called](Result<TeachResult> r) {
      if (called->exchange(true)) return;  // only the first answer counts
      channel->Post([weak, id, r = std::move(r)]() mutable {
        if (auto self = weak.lock()) self->FinishTeach(id, std::move(r));
      });
    };
    Status threw;
    try {
      core_->service->Teach(FromProto(q.teach()), done);
      return;
    } catch (const std::exception& e) {
      threw = Internal(std::string("pose service failed: ") + e.what());
    } catch (...) {
      threw = Internal("pose service failed with an unknown exception");
    }
    done(threw);  // no-op when the service answered before throwing
  }

  void FinishTeach(uint64_t request_id, Result<TeachResult> r) {
    --pending_replies_;
    if (closed_ || failing_) return;
    v1::Message m;
    v1::Reply* reply = m.mutable_reply();
    reply->set_request_id(request_id);
    if (r.ok())
      ToProto(*r, reply->mutable_teach());
    else
      ToProto(r.status(), reply->mutable_error());
    SendReply(&m);
    MaybeResumeReading();
  }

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
  size_t pending_replies_ = 0;  // Teach calls not yet answered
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

Buffer ServerCore::Encode(const v1::Message& m) const {
  auto out = std::make_shared<std::string>();
  if (Status s = AppendFrame(m, out.get(), options.max_frame_bytes); !s.ok()) {
    CVBAR_LOG(kWarn, "net", "not sending a message: %s", s.ToString().c_str());
    return nullptr;
  }
  return out;
}

Buffer ServerCore::DescriptionsMessage() {
  std::vector<ObjectInfo> known;
  try {
    known = service->ListObjects();
  } catch (const std::exception& e) {
    CVBAR_LOG(kError, "net", "PoseService::ListObjects threw: %s", e.what());
  } catch (...) {
  }
  v1::Message m;
  BuildDescriptions(object_ids, known, m.mutable_descriptions());
  return Encode(m);
}

void ServerCore::BroadcastDescriptions() {
  Buffer b = DescriptionsMessage();
  for (const auto& s : sessions)
    if (s->subscribed() && s->subscription().by_id) s->EnqueueDescriptions(b);
}

void ServerCore::DrainPublished() {
  for (const auto& f : published.Take()) DeliverFrame(f);
}

void ServerCore::DrainPublishedWorld() {
  for (const Buffer& world : published_world.Take()) {  // one (capacity 1)
    last_world = world;
    for (const auto& s : sessions)
      if (s->subscribed()) s->EnqueueWorld(world);
  }
}

void ServerCore::DeliverFrame(const std::shared_ptr<FrameEncodings>& encodings) {
  // by_id frames need ids for every name first; a new name is a new object
  // set, so by_id subscribers get descriptions before the frame.
  bool by_id = false;
  for (const auto& s : sessions) by_id = by_id || (s->subscribed() && s->filter().by_id());
  if (by_id) {
    std::vector<std::string> names;
    for (const v1::ObjectPose& o : encodings->frame().objects()) names.push_back(o.name());
    if (object_ids.Register(names)) BroadcastDescriptions();
  }
  const int64_t now = MonotonicNowNs();
  batching = send_pool.helpers() > 0;
  for (const auto& s : sessions)
    if (s->subscribed()) s->OfferFrame(encodings, now);
  batching = false;
  if (batch.empty()) return;
  batch_jobs.clear();
  for (const auto& s : batch) batch_jobs.push_back(s->PendingSend());
  send_pool.Run(batch_jobs);
  for (size_t i = 0; i < batch.size(); ++i) batch[i]->FinishSend(batch_jobs[i]);
  batch.clear();
}

Status ServerCore::OpenUdp(const asio::ip::address& address) {
  const int want = options.udp_port;
  Status s = udp.Open(address, want < 0 ? bound_port.load() : want);
  if (!s.ok() && want < 0) s = udp.Open(address, 0);  // that number is taken: any port
  if (!s.ok() && want > 0) return s;                  // exactly this port, or fail
  if (!s.ok()) CVBAR_LOG(kWarn, "net", "no UDP stream: %s", s.ToString().c_str());
  return OkStatus();
}

void ServerCore::OnUdpHandshake(const std::string& nonce, const udp::endpoint& from) {
  auto it = udp_sessions.find(nonce);
  if (it == udp_sessions.end() || !it->second->MayTakeUdpHandshake(from)) {
    ++udp_handshakes_refused;
    return;
  }
  ++udp_handshakes;  // before the answer goes out: whoever sees it sees the count
  it->second->TakeUdpHandshake(from);
}

void ServerCore::OnUdpUnreachable(const udp::endpoint& to, int error) {
  for (const auto& s : sessions) s->OnUdpUnreachable(to, error);
}

void ServerCore::Run() {
  for (;;) {
    try {
      io.run();
      return;
    } catch (const std::exception& e) {  // handlers do not throw; belt and braces
      CVBAR_LOG(kError, "net", "io handler threw: %s", e.what());
    } catch (...) {
      CVBAR_LOG(kError, "net", "io handler threw an unknown exception");
    }
  }
}

void ServerCore::DoAccept() {
  acceptor.async_accept([this](const boost::system::error_code& ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec) {
      if (ec == asio::error::operation_aborted) return;
      // E.g. out of file descriptors: back off instead of spinning.
      CVBAR_LOG(kWarn, "net", "accept failed: %s", ErrorText(ec).c_str());
      accept_retry.expires_after(std::chrono::milliseconds(100));
      accept_retry.async_wait([this](const boost::system::error_code& e) {
        if (!e && acceptor.is_open()) DoAccept();
      });
      return;
    }
    auto session = std::make_shared<PoseSession>(this, std::move(socket));
    sessions.insert(session);
    if (clients.load() >= static_cast<size_t>(options.max_clients)) {
      session->Reject(ResourceExhausted("server is full (" + std::to_string(options.max_clients) +
                                        " clients)"));
    } else {
      session->Start();
    }
    DoAccept();
  });
}

void ServerCore::DoStop() {
  boost::system::error_code ec;
  acceptor.close(ec);
  accept_retry.cancel();
  auto copy = sessions;
  for (const auto& s : copy) s->Close("server stopping");
  sessions.clear();
  udp_sessions.clear();
  udp.Close();
  last_world.reset();
  work.reset();
}

}  // namespace

struct PoseServer::Impl : ServerCore {
  using ServerCore::ServerCore;
};

Status PoseServer::Options::Check() const {
  if (bind_address.empty()) return InvalidArgument("pose_server.bind_address: must not be empty");
  if (port < 0 || port > 65535)
    return InvalidArgument("pose_server.port: must be in [0, 65535], got " + std::to_string(port));
  if (max_clients < 1)
    return InvalidArgument("pose_server.max_clients: must be >= 1, got " +
                           std::to_string(max_clients));
  if (max_queued_frames < 1) return InvalidArgument("pose_server.max_queued_frames: must be >= 1");
  if (max_frame_bytes < 1024 || max_frame_bytes > (size_t{1} << 30))
    return InvalidArgument("pose_server.max_frame_bytes: must be in [1024, 2^30], got " +
                           std::to_string(max_frame_bytes));
  if (send_buffer_bytes < 0)
    return InvalidArgument("pose_server.send_buffer_bytes: must be >= 0 (0: OS default), got " +
                           std::to_string(send_buffer_bytes));
  if (send_threads < 0 || send_threads > 16)
    return InvalidArgument("pose_server.send_threads: must be in [0, 16], got " +
                           std::to_string(send_threads));
  if (linger_ms < 0)
    return InvalidArgument("pose_server.linger_ms: must be >= 0, got " + std::to_string(linger_ms));
  if (hello_timeout_ms < 1)
    return InvalidArgument("pose_server.hello_timeout_ms: must be >= 1, got " +
                           std::to_string(hello_timeout_ms));
  if (write_timeout_ms < 1)
    return InvalidArgument("pose_server.write_timeout_ms: must be >= 1, got " +
                           std::to_string(write_timeout_ms));
  if (idle_timeout_ms < 0)
    return InvalidArgument("pose_server.idle_timeout_ms: must be >= 0 (0: none), got " +
                           std::to_string(idle_timeout_ms));
  if (udp_port < -1 || udp_port > 65535)
    return InvalidArgument(
        "pose_server.udp_port: must be in [-1, 65535] (-1: the TCP port's number, 0: any), got " +
        std::to_string(udp_port));
  if (udp_lease_ms < 100 || udp_lease_ms > 600'000)
    return InvalidArgument("pose_server.udp_lease_ms: must be in [100, 600000], got " +
                           std::to_string(udp_lease_ms));
  if (!(udp_max_datagrams_per_s >= 1 && udp_max_datagrams_per_s <= 1e6))
    return InvalidArgument("pose_server.udp_max_datagrams_per_s: must be in [1, 1e6], got " +
                           std::to_string(udp_max_datagrams_per_s));
  // Linux limits: TCP_KEEPIDLE and TCP_KEEPINTVL <= 32767 s, TCP_KEEPCNT <= 127.
  if (keepalive_idle_s < 0 || keepalive_idle_s > 32767)
    return InvalidArgument("pose_server.keepalive_idle_s: must be in [0, 32767] (0: off), got " +
                           std::to_string(keepalive_idle_s));
  if (keepalive_idle_s > 0 && (keepalive_interval_s < 1 || keepalive_interval_s > 32767))
    return InvalidArgument("pose_server.keepalive_interval_s: must be in [1, 32767], got " +
                           std::to_string(keepalive_interval_s));
  if (keepalive_idle_s > 0 && (keepalive_count < 1 || keepalive_count > 127))
    return InvalidArgument("pose_server.keepalive_count: must be in [1, 127], got " +
                           std::to_string(keepalive_count));
  return OkStatus();
}

PoseServer::PoseServer(PoseService* service, Options options)
    : impl_(std::make_unique<Impl>(service, std::move(options))) {
  CVBAR_CHECK(service != nullptr);
}

PoseServer::~PoseServer() {
  Stop();
  // Phase 2: the io thread is joined; sessions, acceptor and io_context are
  // freed with impl_.
}

Status PoseServer::Start() {
  Impl& d = *impl_;
  if (d.running.load()) return FailedPrecondition("pose server: already started");
  CVBAR_RETURN_IF_ERROR(d.options.Check());
  boost::system::error_code ec;
  const asio::ip::address address = asio::ip::make_address(d.options.bind_address, ec);
  if (ec)
    return InvalidArgument("pose_server.bind_address: '" + d.options.bind_address +
                           "' is not an IP address");
  const tcp::endpoint endpoint(address, static_cast<uint16_t>(d.options.port));
  const std::string where = EndpointText(endpoint);
  d.tokens.reset();
  if (!d.options.token_file.empty()) {
    Result<TokenTable> tokens = LoadTokenFile(d.options.token_file);
    if (!tokens.ok())
      return Status(tokens.status().code(), "pose_server.token_file: " + tokens.status().message());
    d.tokens = std::move(tokens).value();
  } else if (!address.is_loopback()) {
    return InvalidArgument("pose_server.token_file: required to bind " + d.options.bind_address +
                           " (not a loopback address): without tokens any host could teach or "
                           "retune the tracker");
  }
  auto fail = [&](const std::string& what) {
    boost::system::error_code ignored;
    d.acceptor.close(ignored);
    return Unavailable(where + ": " + what);
  };
  d.acceptor.open(endpoint.protocol(), ec);
  if (ec) return fail(ErrorText(ec));
  // SO_REUSEADDR lets a restarted daemon bind while old connections sit in
  // TIME_WAIT; it does not let two listeners share a port on Linux.
  d.acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  d.acceptor.bind(endpoint, ec);
  if (ec) return fail(ErrorText(ec));
  d.acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return fail(ErrorText(ec));
  d.bound_port = d.acceptor.local_endpoint(ec).port();
  if (Status u = d.OpenUdp(address); !u.ok()) {
    boost::system::error_code ignored;
    d.acceptor.close(ignored);
    d.bound_port = 0;
    return u;
  }

  d.published.Clear();  // what a previous run left
  d.published_world.Clear();
  d.io.restart();
  d.work.emplace(d.io.get_executor());
  d.running = true;
  d.DoAccept();
  d.udp.StartReceiving(
      [&d](const std::string& nonce, const udp::endpoint& from) { d.OnUdpHandshake(nonce, from); },
      [&d](const udp::endpoint& to, int error) { d.OnUdpUnreachable(to, error); });
  d.thread = std::thread([&d] { d.Run(); });
  CVBAR_LOG(
      kInfo, "net", "pose server listening on %s",
      EndpointText(tcp::endpoint(address, static_cast<uint16_t>(d.bound_port.load()))).c_str());
  if (d.tokens)
    CVBAR_LOG(kInfo, "net", "clients must authenticate: %zu token%s from %s",
              d.tokens->tokens.size(), d.tokens->tokens.size() == 1 ? "" : "s",
              d.options.token_file.c_str());
  return OkStatus();
}

int PoseServer::port() const { return impl_->bound_port.load(); }
bool PoseServer::running() const { return impl_->running.load(); }
size_t PoseServer::client_count() const { return impl_->clients.load(); }
uint64_t PoseServer::frames_dropped() const { return impl_->dropped.load(); }
ServerStats PoseServer::stats() const { return impl_->CurrentStats(); }

void PoseServer::Publish(const PoseFrame& frame) {
  Impl* d = impl_.get();
  if (!d->running.load() || d->subscribers.load() == 0) return;
  v1::Message m;
  ToProto(frame, m.mutable_pose_frame());
  // Serialised once here, unframed: subscribers with options share the
  // io thread's encodings (FrameEncodings), and each adds its stream_seq.
  Status s;
  if (m.ByteSizeLong() > d->options.max_frame_bytes)
    s = ResourceExhausted("frame of " + std::to_string(m.ByteSizeLong()) +
                          " bytes exceeds the maximum frame size of " +
                          std::to_string(d->options.max_frame_bytes) + " bytes");
  if (!s.ok()) {
    const int64_t now = MonotonicNowNs();
    int64_t last = d->oversize_warned_ns.load();
    if (now - last > 1'000'000'000 && d->oversize_warned_ns.compare_exchange_strong(last, now))
      CVBAR_LOG(kWarn, "net", "PoseFrame %llu not published: %s",
                static_cast<unsigned long long>(frame.seq), s.ToString().c_str());
    return;
  }
  auto all = std::make_shared<const std::string>(m.SerializeAsString());
  auto encodings = std::make_shared<FrameEncodings>(std::move(*m.mutable_pose_frame()),
                                                    std::move(all), d->options.max_frame_bytes);
  if (d->published.Push(std::move(encodings))) asio::post(d->io, [d] { d->DrainPublished(); });
}

void PoseServer::PublishWorld(const WorldSnapshot& world) {
  Impl* d = impl_.get();
  if (!d->running.load()) return;
  v1::Message m;
  ToProto(world, m.mutable_world());
  Buffer buf = d->Encode(m);
  if (!buf) return;
  if (d->published_world.Push(std::move(buf))) asio::post(d->io, [d] { d->DrainPublishedWorld(); });
}

void PoseServer::Stop() {
  Impl& d = *impl_;
  if (!d.thread.joinable()) return;
  CVBAR_CHECK(std::this_thread::get_id() != d.thread.get_id());  // not from a handler
  d.running = false;
  // Phase 1: close everything on the io thread; run() returns once the
  // aborted handlers have run and released their sessions.
  asio::post(d.io, [&d] { d.DoStop(); });
  d.thread.join();
  d.bound_port = 0;
  d.subscribers = 0;
}

}  // namespace cvbar
