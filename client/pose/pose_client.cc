#include "client/pose/pose_client.h"

#include <algorithm>
#include <array>
#include <boost/asio.hpp>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include "proto/convert.h"
#include "proto/datagram.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "server/base/log.h"

// Design: no background thread. Every call drives the client's own
// io_context with a deadline (io_context::run_until), so a call either
// completes or returns kDeadlineExceeded, and nothing runs between calls.
// Before waiting, each call drains whatever the socket already holds
// (non-blocking reads) so PoseFrames never pile up behind a slow caller: only
// the newest one is kept (as a proto, converted when returned). The chores a
// background thread would do -- the periodic ClockSync, the UDP-to-TCP
// fallback -- run inside whichever call is waiting when they fall due.

namespace cvbar {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using udp = asio::ip::udp;
using Clock = std::chrono::steady_clock;

constexpr size_t kReadChunkBytes = 64 * 1024;
// Bound on one drain pass so a flood of frames cannot starve the caller.
constexpr int kMaxDrainChunks = 64;
// UdpHandshake resend interval until the daemon answers; afterwards the
// handshake is renewed every lease / 5 (Hello.udp_lease_ms).
constexpr int kUdpHandshakeRetryMs = 100;

std::string ErrorText(const boost::system::error_code& ec) {
  std::string s = ec.message();
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

Clock::time_point DeadlineAfter(int ms) { return Clock::now() + std::chrono::milliseconds(ms); }

}  // namespace

Status PoseClient::Options::Check() const {
  if (host.empty()) return InvalidArgument("pose_client.host: must not be empty");
  if (port < 1 || port > 65535)
    return InvalidArgument("pose_client.port: must be in [1, 65535], got " + std::to_string(port));
  if (connect_timeout_ms < 1)
    return InvalidArgument("pose_client.connect_timeout_ms: must be >= 1, got " +
                           std::to_string(connect_timeout_ms));
  if (query_timeout_ms < 1)
    return InvalidArgument("pose_client.query_timeout_ms: must be >= 1, got " +
                           std::to_string(query_timeout_ms));
  if (max_frame_bytes < 1 || max_frame_bytes > (size_t{1} << 30))
    return InvalidArgument("pose_client.max_frame_bytes: must be in [1, 2^30], got " +
                           std::to_string(max_frame_bytes));
  if (!std::isfinite(max_rate_hz) || max_rate_hz < 0)
    return InvalidArgument(
        "pose_client.max_rate_hz: must be finite and >= 0 (0: every frame), got " +
        std::to_string(max_rate_hz));
  for (const std::string& o : objects)
    if (o.empty()) return InvalidArgument("pose_client.objects: empty object name");
  if (udp_port < 0 || udp_port > 65535)
    return InvalidArgument("pose_client.udp_port: must be in [0, 65535], got " +
                           std::to_string(udp_port));
  if (udp_fallback_ms < 1)
    return InvalidArgument("pose_client.udp_fallback_ms: must be >= 1, got " +
                           std::to_string(udp_fallback_ms));
  if (clock_sync_burst < 0 || clock_sync_burst > 64)
    return InvalidArgument("pose_client.clock_sync_burst: must be in [0, 64], got " +
                           std::to_string(clock_sync_burst));
  if (clock_sync_interval_ms < 0)
    return InvalidArgument("pose_client.clock_sync_interval_ms: must be >= 0 (0: never), got " +
                           std::to_string(clock_sync_interval_ms));
  return OkStatus();
}

struct PoseClient::Impl {
  explicit Impl(Options o)
      : options(std::move(o)),
        where(options.host + ":" + std::to_string(options.port)),
        decoder(FrameDecoder::Options{
            std::clamp<size_t>(options.max_frame_bytes, 1, size_t{1} << 30)}) {}

  Options options;
  std::string where;  // "127.0.0.1:7700"
  asio::io_context io;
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

  // Runs the io_context until `done` or the deadline; on timeout `cancel` is
  // called and the aborted handler is run to completion. True when done.
  bool RunUntil(const bool& done, Clock::time_point deadline, const std::function<void()>& cancel) {
    io.restart();
    io.run_until(deadline);
    if (!done) {
      cancel();
      io.restart();
      io.run();
    }
    return done;
  }

  void CloseSocket() {
    boost::system::error_code ec;
    if (socket.is_open()) {
      socket.shutdown(tcp::socket::shutdown_both, ec);
      socket.close(ec);
    }
    CloseUdp();
    stream.udp_active = false;
    connected = false;
    subscribed = false;
  }

  // Marks the connection dead; returns the UNAVAILABLE status to report.
  Status Lost(const std::string& why) {
    std::string msg = "connection to " + where + " lost: " + why;
    if (!server_error.ok()) msg += " (server said " + server_error.ToString() + ")";
    CloseSocket();
    lost_reason = Unavailable(msg);
    CVBAR_LOG(kDebug, "net", "%s", msg.c_str());
    return lost_reason;
  }

  void ResetSessionState() {
    decoder.Reset();
    got_hello = false;
    info = ServerInfo{};
    role.clear();
    server_error = OkStatus();
    pending_id = 0;
    reply.reset();
    newest.Clear();
    frames_received = frames_returned = 0;
    world.reset();
    sync.Reset();
    clock_pending.clear();
    clock_unsupported = false;
    id_names.clear();
    descriptions_version = 0;
    stream_seq.Reset();
    stream = PoseClient::StreamStats{};
    udp_server_port = 0;
    udp_nonce.clear();
    udp_lease_ms = 0;
  }

  Status Dial() {
    CVBAR_RETURN_IF_ERROR(options.Check());
    CloseSocket();
    ResetSessionState();
    const Clock::time_point deadline = DeadlineAfter(options.connect_timeout_ms);
    const std::string prefix = "cannot connect to " + where + ": ";

    tcp::resolver resolver(io);
    bool resolved = false;
    boost::system::error_code ec;
    tcp::resolver::results_type endpoints;
    resolver.async_resolve(options.host, std::to_string(options.port),
                           [&](const boost::system::error_code& e, tcp::resolver::results_type r) {
                             ec = e;
                             endpoints = std::move(r);
                             resolved = true;
                           });
    if (!RunUntil(resolved, deadline, [&] { resolver.cancel(); }) ||
        ec == asio::error::operation_aborted)
      return Unavailable(prefix + "name lookup timed out");
    if (ec) return Unavailable(prefix + ErrorText(ec));

    // The Hello's t0: the server cannot send it before the connect began
    // (taken after, it could postdate the Hello and break the bound).
    connected_ns = Now();
    bool dialled = false;
    asio::async_connect(socket, endpoints,
                        [&](const boost::system::error_code& e, const tcp::endpoint&) {
                          ec = e;
                          dialled = true;
                        });
    if (!RunUntil(dialled, deadline,
                  [&] {
                    boost::system::error_code ig;
                    socket.close(ig);
                  }) ||
        ec == asio::error::operation_aborted) {
      CloseSocket();
      return Unavailable(prefix + "timed out after " + std::to_string(options.connect_timeout_ms) +
                         " ms");
    }
    if (ec) {
      CloseSocket();
      return Unavailable(prefix + ErrorText(ec));
    }
    socket.set_option(tcp::no_delay(true), ec);
    socket.non_blocking(true, ec);  // for Drain(); async operations are unaffected
    connected = true;
    next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);  // not before the burst

    Status s = WaitFor([&] { return got_hello || !server_error.ok(); }, deadline);
    if (!server_error.ok()) {  // e.g. RESOURCE_EXHAUSTED: server is full
      Status why(server_error.code(), prefix + server_error.message());
      CloseSocket();
      return why;
    }
    if (!s.ok()) {
      CloseSocket();
      if (s.code() == StatusCode::kDeadlineExceeded)
        return Status(StatusCode::kDeadlineExceeded,
                      prefix + "no Hello within " + std::to_string(options.connect_timeout_ms) +
                          " ms (not a cvbar pose server?)");
      return Unavailable(prefix + s.message());
    }
    CVBAR_LOG(kDebug, "net", "connected to %s ('%s', protocol %u)", where.c_str(),
              info.server_name.c_str(), info.protocol_version);
    // Authenticate before anything else: the server refuses other queries
    // (ClockSync included) and Subscribe from an unauthenticated session.
    if (!info.auth_required) {
      role = "control";
    } else if (Status a = Authenticate(deadline); !a.ok()) {
      CloseSocket();
      lost_reason = a;
      return a;
    }
    next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);  // not during the burst
    if (options.clock_sync_burst > 0) {
      if (Status cs = SyncClock(options.clock_sync_burst); !cs.ok())
        CVBAR_LOG(kDebug, "net", "%s: no clock sync: %s", where.c_str(), cs.ToString().c_str());
    }
    next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);
    return OkStatus();
  }

  // Sends Options::token and waits for the AuthResult (by hand, not through
  // Call: that could dial again).
  Status Authenticate(Clock::time_point deadline) {
    const std::string prefix = "cannot connect to " + where + ": ";
    if (options.token.empty())
      return Status(StatusCode::kUnauthenticated,
                    prefix + "the server requires a token (--token-file FILE or CVBAR_TOKEN)");
    v1::Message m;
    v1::Query* q = m.mutable_query();
    q->set_request_id(next_request_id++);
    q->mutable_authenticate()->set_token(options.token);
    pending_id = q->request_id();
    reply.reset();
    Status s = Send(m, deadline);
    if (s.ok()) s = WaitFor([&] { return reply.has_value() || !server_error.ok(); }, deadline);
    pending_id = 0;
    if (!s.ok() || !reply) {
      if (!server_error.ok()) return Status(server_error.code(), prefix + server_error.message());
      return Status(s.code(), prefix + "authenticating: " + s.message());
    }
    v1::Reply r = std::move(*reply);
    reply.reset();
    if (r.result_case() == v1::Reply::kError) {
      const Status e = FromProto(r.error());
      return Status(e.code(), prefix + e.message());
    }
    if (r.result_case() != v1::Reply::kAuth) return WrongKind("Authenticate", r);
    role = r.auth().role();
    CVBAR_LOG(kDebug, "net", "authenticated to %s: role %s", where.c_str(), role.c_str());
    return OkStatus();
  }

  // ---- clock sync

  Status SendClockSync(uint64_t* id) {
    v1::Message m;
    *id = next_request_id++;
    m.mutable_query()->set_request_id(*id);
    const int64_t t0 = Now();
    m.mutable_query()->mutable_clock_sync()->set_client_send_ns(t0);
    clock_pending[*id] = t0;
    return Send(m, DeadlineAfter(options.query_timeout_ms));
  }

  // Blocking exchanges, one after the other.
  Status SyncClock(int exchanges) {
    for (int i = 0; i < exchanges && !clock_unsupported; ++i) {
      uint64_t id = 0;
      CVBAR_RETURN_IF_ERROR(SendClockSync(&id));
      Status s = WaitFor([&] { return clock_pending.count(id) == 0; },
                         DeadlineAfter(options.query_timeout_ms));
      if (!s.ok()) {
        clock_pending.erase(id);
        return s;
      }
    }
    if (clock_unsupported) return Unimplemented("server " + where + " does not answer ClockSync");
    return OkStatus();
  }

  // The periodic exchange: sent now, answered whenever a later read sees it.
  void MaybeSyncClock() {
    if (!connected || clock_unsupported || options.clock_sync_interval_ms <= 0) return;
    if (info.auth_required && role.empty()) return;  // not yet authenticated: it would be refused
    if (Clock::now() < next_clock_sync) return;
    next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);
    if (clock_pending.size() > 4) clock_pending.clear();  // unanswered: forget them
    uint64_t id = 0;
    (void)SendClockSync(&id);  // a failed send marks the connection lost
  }

  // A Reply to one of our ClockSyncs: one sample (t3 = now).
  void OnClockReply(const v1::Reply& r, int64_t t0) {
    if (r.result_case() != v1::Reply::kClock) {
      clock_unsupported = true;
      return;
    }
    const int64_t t3 = Now();
    const v1::ClockSyncResult& c = r.clock();
    if (c.client_send_ns() != t0) return;  // not our stamp: ignore
    (void)sync.Add({t0, c.server_receive_ns(), c.server_send_ns(), t3});
  }

  // ---- frames

  // Counts stream_seq gaps, stale and held frames (StreamSeqTracker); false
  // for a frame not to show.
  bool TakeStreamSeq(uint64_t seq) {
    if (seq == 0) return true;  // over TCP from an older server: no stream_seq
    const StreamSeqTracker::Verdict v = stream_seq.Take(seq);
    stream.frames_lost = stream_seq.lost();
    stream.frames_stale = stream_seq.stale() + stream_seq.held();
    stream.frames_resynced = stream_seq.resyncs();
    return v == StreamSeqTracker::kTaken;
  }

  void TakeFrame(v1::PoseFrame* f) {
    if (!TakeStreamSeq(f->stream_seq())) return;
    newest.Swap(f);
    ++frames_received;
    ++stream.frames_received;
  }

  void TakeDescriptions(const v1::ObjectDescriptions& d) {
    if (d.version() < descriptions_version) return;
    descriptions_version = d.version();
    id_names.clear();
    for (const auto& o : d.objects()) id_names[o.id()] = o.name();
  }

  // True when the newest frame carries an id no description has named yet.
  bool NewestHasUnknownIds() const {
    for (const v1::ObjectPose& o : newest.objects())
      if (o.name().empty() && o.id() != 0 && !id_names.count(o.id())) return true;
    return false;
  }

  // The newest frame as plain structs, ids resolved to names.
  PoseFrame NewestFrame() const {
    PoseFrame f = FromProto(newest);
    for (int i = 0; i < newest.objects_size() && i < static_cast<int>(f.objects.size()); ++i) {
      const v1::ObjectPose& o = newest.objects(i);
      if (!o.name().empty() || o.id() == 0) continue;
      auto it = id_names.find(o.id());
      f.objects[i].name = it != id_names.end() ? it->second : "#" + std::to_string(o.id());
    }
    return f;
  }

  // One datagram: from the daemon's exact UDP endpoint (the connected
  // socket filters; checked again) and carrying this session's nonce, else
  // dropped unread. The handshake's answer, or a pose_frame.
  void TakeDatagram(size_t n) {
    v1::Message m;
    const DatagramKind kind =
        usender == userver ? ParseDaemonDatagram(std::string_view(ubuf.data(), n), udp_nonce, &m)
                           : DatagramKind::kRejected;
    if (kind == DatagramKind::kRejected) {
      ++stream.udp_rejected;
      return;
    }
    const bool frame = kind == DatagramKind::kPoseFrame;
    if (options.drop_datagram_for_test &&
        options.drop_datagram_for_test(frame ? m.pose_frame().stream_seq() : 0))
      return;
    udp_fallback_at.reset();  // UDP works
    if (!udp_acked) {
      udp_acked = true;
      udp_handshake_at = Clock::now() + UdpRenewInterval();
    }
    if (!frame) return;
    const uint64_t before = frames_received;
    TakeFrame(m.mutable_pose_frame());
    if (frames_received > before) ++stream.udp_datagrams;
  }

  std::chrono::milliseconds UdpRenewInterval() const {
    return std::chrono::milliseconds(std::max(udp_lease_ms / 5, 10));
  }

  // Sends the UdpHandshake when due: every kUdpHandshakeRetryMs until the
  // daemon answered, then every lease / 5 (a lost renewal is resent then).
  void MaybeSendUdpHandshake() {
    if (!udp_handshake_at || !usock.is_open() || Clock::now() < *udp_handshake_at) return;
    boost::system::error_code ec;  // a full buffer or an ICMP error: the next one
    usock.send(asio::buffer(udp_handshake), 0, ec);
    udp_handshake_at = Clock::now() + (udp_acked ? UdpRenewInterval()
                                                 : std::chrono::milliseconds(kUdpHandshakeRetryMs));
  }

  void CloseUdp() {
    boost::system::error_code ec;
    if (usock.is_open()) usock.close(ec);
    udp_fallback_at.reset();
    udp_handshake_at.reset();
    udp_acked = false;
  }

  void DrainUdp() {
    if (!usock.is_open()) return;
    MaybeSendUdpHandshake();
    for (int i = 0; i < kMaxDrainChunks * 4; ++i) {
      boost::system::error_code ec;
      const size_t n = usock.receive_from(asio::buffer(ubuf), usender, 0, ec);
      if (ec) return;  // would_block, or an ICMP error: nothing to read
      TakeDatagram(n);
    }
  }

  // Binds the local UDP port on the TCP connection's interface and connects
  // it to the daemon's UDP endpoint (the TCP peer's address, Hello.udp_port):
  // the kernel then delivers datagrams from there only.
  Status OpenUdp() {
    if (usock.is_open()) return OkStatus();
    boost::system::error_code ec;
    const tcp::endpoint local = socket.local_endpoint(ec);
    if (ec) return Unavailable("UDP: " + ErrorText(ec));
    const tcp::endpoint remote = socket.remote_endpoint(ec);
    if (ec) return Unavailable("UDP: " + ErrorText(ec));
    const udp::endpoint bind_to(local.address(), static_cast<uint16_t>(options.udp_port));
    userver = udp::endpoint(remote.address(), udp_server_port);
    usock.open(bind_to.protocol(), ec);
    if (!ec) usock.bind(bind_to, ec);
    if (!ec) usock.connect(userver, ec);
    if (!ec) usock.non_blocking(true, ec);
    if (!ec) usock.set_option(asio::socket_base::receive_buffer_size(1 << 20), ec);
    if (ec) {
      boost::system::error_code ig;
      usock.close(ig);
      return Unavailable("cannot open UDP port " + std::to_string(options.udp_port) + " on " +
                         local.address().to_string() + ": " + ErrorText(ec));
    }
    return OkStatus();
  }

  // No datagram (not even the handshake's answer) within udp_fallback_ms
  // of subscribing: back to TCP.
  Status MaybeFallBackToTcp() {
    if (!udp_fallback_at || Clock::now() < *udp_fallback_at || !connected) return OkStatus();
    CVBAR_LOG(kWarn, "net", "no UDP datagram from %s within %d ms; streaming over TCP",
              where.c_str(), options.udp_fallback_ms);
    ++stream.udp_fallbacks;
    return SendSubscribe(/*udp=*/false);
  }

  // Handles every complete frame in the decoder.
  Status Process() {
    v1::Message m;
    for (;;) {
      Result<bool> got = decoder.Next(&m);
      if (!got.ok()) return Lost("bad frame from server: " + got.status().ToString());
      if (!*got) return OkStatus();
      switch (m.body_case()) {
        case v1::Message::kHello:
          info = FromProto(m.hello());
          got_hello = true;
          udp_server_port = static_cast<uint16_t>(std::min<uint32_t>(m.hello().udp_port(), 65535));
          udp_nonce = m.hello().udp_nonce();
          udp_lease_ms = static_cast<int>(std::min<uint32_t>(m.hello().udp_lease_ms(), 600'000));
          if (info.server_time_ns != 0)  // a first, coarse sample: t1 = t2 = the send
            (void)sync.Add({connected_ns, info.server_time_ns, info.server_time_ns, Now()});
          break;
        case v1::Message::kPoseFrame:
          TakeFrame(m.mutable_pose_frame());
          break;
        case v1::Message::kDescriptions:
          TakeDescriptions(m.descriptions());
          break;
        case v1::Message::kWorld:
          world = FromProto(m.world());
          break;
        case v1::Message::kReply:
          if (auto it = clock_pending.find(m.reply().request_id()); it != clock_pending.end()) {
            const int64_t t0 = it->second;
            clock_pending.erase(it);
            OnClockReply(m.reply(), t0);
          } else if (pending_id != 0 && m.reply().request_id() == pending_id) {
            reply.emplace();
            reply->Swap(m.mutable_reply());
          }  // else: the answer to a query that already timed out
          break;
        case v1::Message::kError:
          server_error = FromProto(m.error());
          break;
        default:  // bodies from a newer server, or client-to-server kinds
          break;
      }
    }
  }

  // Reads what the socket already holds, without waiting.
  Status Drain() {
    if (!connected)
      return lost_reason.ok() ? Unavailable("not connected to " + where) : lost_reason;
    DrainUdp();
    for (int i = 0; i < kMaxDrainChunks; ++i) {
      boost::system::error_code ec;
      const size_t n = socket.read_some(asio::buffer(buf), ec);
      if (ec == asio::error::would_block || ec == asio::error::try_again) return OkStatus();
      if (ec == asio::error::eof) return Lost("server closed the connection");
      if (ec) return Lost(ErrorText(ec));
      decoder.Feed(buf.data(), n);
      CVBAR_RETURN_IF_ERROR(Process());
    }
    return OkStatus();
  }

  // Waits for a read on the TCP socket or the UDP socket (or the deadline)
  // and handles what arrived.
  Status ReadOnce(Clock::time_point deadline) {
    if (!usock.is_open()) return ReadTcpOnce(deadline);
    if (Clock::now() >= deadline) return Status(StatusCode::kDeadlineExceeded, "timed out");
    bool tcp_done = false, udp_done = false;
    boost::system::error_code ec, uec;
    size_t n = 0, un = 0;
    socket.async_read_some(asio::buffer(buf), [&](const boost::system::error_code& e, size_t k) {
      ec = e;
      n = k;
      tcp_done = true;
    });
    usock.async_receive_from(asio::buffer(ubuf), usender,
                             [&](const boost::system::error_code& e, size_t k) {
                               uec = e;
                               un = k;
                               udp_done = true;
                             });
    io.restart();
    while (!tcp_done && !udp_done && Clock::now() < deadline) io.run_one_until(deadline);
    boost::system::error_code ig;
    if (!tcp_done) socket.cancel(ig);
    if (!udp_done) usock.cancel(ig);
    io.restart();
    io.run();  // the cancelled handler completes (possibly with data after all)
    if (!uec && un > 0) TakeDatagram(un);
    if (ec == asio::error::operation_aborted)  // the datagram (if any) woke us, or the deadline
      return udp_done && uec != asio::error::operation_aborted
                 ? OkStatus()
                 : Status(StatusCode::kDeadlineExceeded, "timed out");
    if (ec == asio::error::eof) return Lost("server closed the connection");
    if (ec) return Lost(ErrorText(ec));
    decoder.Feed(buf.data(), n);
    return Process();
  }

  Status ReadTcpOnce(Clock::time_point deadline) {
    if (Clock::now() >= deadline) return Status(StatusCode::kDeadlineExceeded, "timed out");
    bool done = false;
    boost::system::error_code ec;
    size_t n = 0;
    socket.async_read_some(asio::buffer(buf), [&](const boost::system::error_code& e, size_t k) {
      ec = e;
      n = k;
      done = true;
    });
    RunUntil(done, deadline, [&] {
      boost::system::error_code ig;
      socket.cancel(ig);
    });
    if (ec == asio::error::operation_aborted)
      return Status(StatusCode::kDeadlineExceeded, "timed out");
    if (ec == asio::error::eof) return Lost("server closed the connection");
    if (ec) return Lost(ErrorText(ec));
    decoder.Feed(buf.data(), n);
    return Process();
  }

  // Meanwhile sends the periodic ClockSync and falls back from UDP to TCP
  // when no datagram came.
  Status WaitFor(const std::function<bool()>& ready, Clock::time_point deadline) {
    CVBAR_RETURN_IF_ERROR(Drain());
    while (!ready()) {
      MaybeSyncClock();
      MaybeSendUdpHandshake();
      CVBAR_RETURN_IF_ERROR(MaybeFallBackToTcp());
      Clock::time_point until = deadline;
      if (udp_fallback_at && *udp_fallback_at < until) until = *udp_fallback_at;
      if (udp_handshake_at && *udp_handshake_at < until)
        until = std::max(*udp_handshake_at, Clock::now());
      if (options.clock_sync_interval_ms > 0 && next_clock_sync < until && !clock_unsupported)
        until = std::max(next_clock_sync, Clock::now());
      Status s = ReadOnce(until);
      if (s.code() == StatusCode::kDeadlineExceeded && until < deadline)
        continue;  // a chore is due
      CVBAR_RETURN_IF_ERROR(s);
    }
    return OkStatus();
  }

  Status Send(const v1::Message& m, Clock::time_point deadline) {
    Result<std::string> frame = EncodeFrame(m, options.max_frame_bytes);
    if (!frame.ok()) return frame.status();
    bool done = false;
    boost::system::error_code ec;
    asio::async_write(socket, asio::buffer(*frame),
                      [&](const boost::system::error_code& e, size_t) {
                        ec = e;
                        done = true;
                      });
    RunUntil(done, deadline, [&] {
      boost::system::error_code ig;
      socket.cancel(ig);
    });
    // A partly written frame desynchronises the stream: the connection is lost either way.
    if (ec == asio::error::operation_aborted) return Lost("write timed out");
    if (ec) return Lost(ErrorText(ec));
    return OkStatus();
  }

  Status SendSubscribe(bool udp = true) {
    v1::Message m;
    v1::Subscribe* sub = m.mutable_subscribe();
    sub->set_client_name(options.client_name);
    sub->set_max_rate_hz(options.max_rate_hz);
    for (const std::string& o : options.objects) sub->add_objects(o);
    sub->set_by_id(options.by_id);
    // UDP needs the handshake's nonce and port; an older daemon (without
    // them) would send datagrams anyone could forge: TCP then.
    const bool offered =
        info.udp_available && udp_nonce.size() == kUdpNonceBytes && udp_server_port != 0;
    const bool use_udp = udp && options.udp && offered;
    if (udp && options.udp && !offered)
      CVBAR_LOG(kWarn, "net", "%s offers no UDP stream with a handshake; streaming over TCP",
                where.c_str());
    if (use_udp) {
      CVBAR_RETURN_IF_ERROR(OpenUdp());
      boost::system::error_code ec;
      sub->set_udp_port(usock.local_endpoint(ec).port());
    } else {
      CloseUdp();
    }
    CVBAR_RETURN_IF_ERROR(Send(m, DeadlineAfter(options.query_timeout_ms)));
    subscribed = true;
    want_subscription = true;
    stream.udp_active = use_udp;
    if (!use_udp) return OkStatus();
    // The handshake, from the socket that will receive; resent until the
    // daemon answers (or a frame comes) or udp_fallback_ms passes, which
    // subscribes again over TCP (MaybeFallBackToTcp).
    udp_handshake = UdpHandshakeDatagram(udp_nonce);
    udp_acked = false;
    udp_fallback_at = DeadlineAfter(options.udp_fallback_ms);
    udp_handshake_at = Clock::now();
    const Clock::time_point deadline = *udp_fallback_at + std::chrono::milliseconds(1000);
    Status s = WaitFor([&] { return udp_acked || !stream.udp_active; }, deadline);
    return s.code() == StatusCode::kDeadlineExceeded ? OkStatus() : s;
  }

  Status Reconnect() {
    const bool resubscribe = want_subscription;
    CVBAR_RETURN_IF_ERROR(Dial());
    if (resubscribe) CVBAR_RETURN_IF_ERROR(SendSubscribe());
    return OkStatus();
  }

  // Makes sure a connection is up (dialling again with auto_reconnect) and
  // notices a connection the server closed since the last call.
  Status Ensure() {
    if (connected) {
      Status s = Drain();
      if (s.ok() || !options.auto_reconnect) return s;
    }
    if (!options.auto_reconnect)
      return lost_reason.ok() ? Unavailable("not connected to " + where + " (call Connect())")
                              : lost_reason;
    return Reconnect();
  }

  bool Retryable(const Status& s, int attempt) const {
    return attempt == 0 && options.auto_reconnect && s.code() == StatusCode::kUnavailable;
  }

  // Sends a Query and waits for its Reply (one retry after a reconnect with
  // auto_reconnect). A Reply carrying an Error becomes that Status.
  Result<v1::Reply> Call(v1::Query query, const char* what) {
    Status last;
    for (int attempt = 0; attempt < 2; ++attempt) {
      last = Ensure();
      if (!last.ok()) {
        if (Retryable(last, attempt)) continue;
        return last;
      }
      const Clock::time_point deadline = DeadlineAfter(options.query_timeout_ms);
      query.set_request_id(next_request_id++);
      pending_id = query.request_id();
      reply.reset();
      v1::Message m;
      *m.mutable_query() = query;
      last = Send(m, deadline);
      if (last.ok()) last = WaitFor([&] { return reply.has_value(); }, deadline);
      pending_id = 0;
      if (last.ok()) {
        v1::Reply r = std::move(*reply);
        reply.reset();
        if (r.result_case() == v1::Reply::kError) return FromProto(r.error());
        return r;
      }
      if (last.code() == StatusCode::kDeadlineExceeded)
        return Status(StatusCode::kDeadlineExceeded,
                      std::string(what) + ": no reply from " + where + " within " +
                          std::to_string(options.query_timeout_ms) + " ms");
      if (!Retryable(last, attempt)) return last;
    }
    return last;
  }

  static Status WrongKind(const char* what, const v1::Reply& r) {
    return Internal(std::string(what) + ": server replied with result kind " +
                    std::to_string(static_cast<int>(r.result_case())));
  }
};

PoseClient::PoseClient(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}

PoseClient::~PoseClient() { Close(); }

Status PoseClient::Connect() {
  impl_->want_subscription = false;
  impl_->lost_reason = OkStatus();
  return impl_->Dial();
}

Status PoseClient::Reconnect() { return impl_->Reconnect(); }

void PoseClient::Close() {
  impl_->CloseSocket();
  impl_->lost_reason = Unavailable("not connected to " + impl_->where + " (closed)");
}

bool PoseClient::connected() const { return impl_->connected; }

const ServerInfo& PoseClient::server_info() const { return impl_->info; }

const std::optional<WorldSnapshot>& PoseClient::latest_world() const { return impl_->world; }

Status PoseClient::Subscribe() {
  Impl& d = *impl_;
  Status last;
  for (int attempt = 0; attempt < 2; ++attempt) {
    last = d.Ensure();
    if (last.ok() && d.subscribed) return OkStatus();
    if (last.ok()) last = d.SendSubscribe();
    if (last.ok() || !d.Retryable(last, attempt)) return last;
  }
  return last;
}

Result<PoseFrame> PoseClient::NextFrame(int timeout_ms) {
  Impl& d = *impl_;
  const Clock::time_point deadline = DeadlineAfter(timeout_ms < 0 ? 0 : timeout_ms);
  Status last;
  for (int attempt = 0; attempt < 2; ++attempt) {
    last = d.Ensure();
    if (last.ok() && !d.subscribed)
      return FailedPrecondition("NextFrame: not subscribed (call Subscribe() first)");
    if (last.ok())
      last = d.WaitFor([&] { return d.frames_received > d.frames_returned; }, deadline);
    if (last.ok()) {
      (void)d.Drain();  // take anything that arrived with it; a loss shows on the next call
      // The server sends descriptions (TCP) before a frame with new ids, but a
      // datagram can overtake them: wait for the TCP side (a loss shows later).
      if (d.NewestHasUnknownIds())
        (void)d.WaitFor([&] { return !d.NewestHasUnknownIds(); },
                        DeadlineAfter(d.options.query_timeout_ms));
      d.frames_returned = d.frames_received;
      return d.NewestFrame();
    }
    if (last.code() == StatusCode::kDeadlineExceeded)
      return Status(StatusCode::kDeadlineExceeded, "NextFrame: no PoseFrame from " + d.where +
                                                       " within " + std::to_string(timeout_ms) +
                                                       " ms");
    if (!d.Retryable(last, attempt)) return last;
  }
  return last;
}

Result<ObjectPose> PoseClient::GetPose(const std::string& name, std::optional<int64_t> at_ns) {
  v1::Query q;
  q.mutable_get_pose()->set_name(name);
  if (at_ns) q.mutable_get_pose()->set_at_ns(*at_ns);
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "GetPose"));
  if (r.result_case() != v1::Reply::kPose) return Impl::WrongKind("GetPose", r);
  return FromProto(r.pose());
}

Result<ObjectPose> PoseClient::GetPoseAtClientTime(const std::string& name, int64_t client_ns) {
  if (!impl_->sync.Estimate(client_ns).valid())
    return FailedPrecondition("GetPoseAtClientTime: no clock estimate for " + impl_->where +
                              " yet (connect first; the server must answer ClockSync)");
  return GetPose(name, ToDaemonTime(client_ns));
}

ClockEstimate PoseClient::clock() const { return impl_->sync.Estimate(impl_->Now()); }

Status PoseClient::SyncClock(int exchanges) {
  CVBAR_RETURN_IF_ERROR(impl_->Ensure());
  return impl_->SyncClock(exchanges);
}

int64_t PoseClient::ToDaemonTime(int64_t client_ns) const {
  return client_ns + impl_->sync.Estimate(client_ns).offset_ns;
}

int64_t PoseClient::ToClientTime(int64_t daemon_ns) const {
  return daemon_ns - impl_->sync.Estimate(impl_->Now()).offset_ns;
}

int64_t PoseClient::NowNs() const { return impl_->Now(); }

PoseClient::StreamStats PoseClient::stream_stats() const { return impl_->stream; }

int PoseClient::udp_local_port() const {
  if (!impl_->usock.is_open()) return 0;
  boost::system::error_code ec;
  const udp::endpoint ep = impl_->usock.local_endpoint(ec);
  return ec ? 0 : ep.port();
}

Result<std::vector<ObjectInfo>> PoseClient::ListObjects() {
  v1::Query q;
  q.mutable_list_objects();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "ListObjects"));
  if (r.result_case() != v1::Reply::kObjects) return Impl::WrongKind("ListObjects", r);
  return FromProto(r.objects());
}

Result<Stats> PoseClient::GetStats() {
  v1::Query q;
  q.mutable_get_stats();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "GetStats"));
  if (r.result_case() != v1::Reply::kStats) return Impl::WrongKind("GetStats", r);
  return FromProto(r.stats());
}

Result<WorldSnapshot> PoseClient::GetWorld() {
  v1::Query q;
  q.mutable_get_world();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "GetWorld"));
  if (r.result_case() != v1::Reply::kWorld) return Impl::WrongKind("GetWorld", r);
  return FromProto(r.world());
}

Result<TeachResult> PoseClient::Teach(const TeachRequest& request) {
  v1::Query q;
  ToProto(request, q.mutable_teach());
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "Teach"));
  if (r.result_case() != v1::Reply::kTeach) return Impl::WrongKind("Teach", r);
  return FromProto(r.teach());
}

Result<Parameter> PoseClient::SetParameter(const std::string& key, const std::string& value) {
  v1::Query q;
  q.mutable_set_parameter()->set_key(key);
  q.mutable_set_parameter()->set_value(value);
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "SetParameter"));
  if (r.result_case() != v1::Reply::kParameter) return Impl::WrongKind("SetParameter", r);
  return FromProto(r.parameter());
}

Result<std::vector<Parameter>> PoseClient::ListParameters() {
  v1::Query q;
  q.mutable_list_parameters();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "ListParameters"));
  if (r.result_case() != v1::Reply::kParameters) return Impl::WrongKind("ListParameters", r);
  return FromProto(r.parameters());
}

const std::string& PoseClient::role() const { return impl_->role; }

Result<std::string> ReadClientToken(const std::string& token_file) {
  if (token_file.empty()) {
    const char* env = std::getenv("CVBAR_TOKEN");
    return std::string(env ? env : "");
  }
  std::ifstream f(token_file);
  if (!f) return NotFound(token_file + ": cannot read the token file");
  std::string line;
  for (int n = 0; n < 10000 && std::getline(f, line); ++n) {
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::string first, second;
    if (!(words >> first)) continue;
    if ((first == "read" || first == "control") && words >> second) return second;
    return first;
  }
  return InvalidArgument(token_file + ": no token in it");
}

}  // namespace cvbar
