// PoseServer: the daemon's network face (module server/net, target
// cvbar_net). Serves cvbar.v1 over TCP: streams PoseFrames to subscribed
// clients and answers their queries through a PoseService.
//
// Threading: one Boost.Asio io_context thread owns every socket and timer, so
// sessions need no locks. Publish() and PublishWorld() may be called from any
// thread (the tracker's): they encode the message once on the caller's
// thread, hand it to the io thread and return at once; the io thread appends
// the shared buffer to each subscribed client's queue. Published frames wait
// for the io thread in a queue of max(64, max_queued_frames): when the io
// thread falls behind, the oldest are dropped (ServerStats::publish_dropped),
// so a slow io thread costs frames, never memory. World snapshots wait the
// same way in a queue of one: a newer snapshot replaces one the io thread has
// not taken yet (ServerStats::world_dropped). A client that reads slower
// than the tracker publishes keeps at most max_queued_frames PoseFrames
// queued -- the oldest are dropped, the tracker never waits.
// Replies are never dropped; instead a client with many unanswered replies
// queued (or Teach replies pending) is not read from until it catches up (TCP
// back-pressure), so memory per client stays bounded.
//
// Session: accept -> Hello (from service->Info()) -> the client may Subscribe
// and send Queries at any time; each Query gets one Reply with its request_id
// (a failed Result becomes Reply.error, the connection stays). Teach is
// answered when the service calls back, possibly after later queries' replies.
// A client that breaks the framing (unparseable payload, length over
// max_frame_bytes) gets one Error message, its socket is half-closed and
// drained for linger_ms, then closed; other clients are unaffected. Clients
// over max_clients get an Error (RESOURCE_EXHAUSTED) instead of Hello.
// Connects and disconnects are logged under module "net".
//
// Access (server/net/access.h): with no token_file every client may do
// everything, which Start() allows only on a loopback bind address. With a
// token_file (required for any other bind address) Hello says
// auth_required and every client, loopback ones included, must first send
// Query.authenticate{token}: until then Subscribe gets a fatal Error and
// other queries Reply.error, both UNAUTHENTICATED. A wrong token gets
// UNAUTHENTICATED (ServerStats::auth_failures); the 5th wrong token in a
// session closes it. A `read` token asking for Teach or SetParameter gets
// PERMISSION_DENIED (ServerStats::permission_denied). Both are logged at most
// once a minute per peer address, not per request.
//
// Logs: every string a peer supplies (client_name, its Error text) is logged
// through LogEscape (server/base/log.h), so it cannot forge lines; the lines
// a peer address can cause (connects, subscribes, rejections, deadlines) are
// limited per address to a burst of 20, then one a second, with the number
// withheld reported; both tables are bounded whatever the number of peers.
//
// Deadlines, so that silent, stalled or half-open peers cannot hold a slot
// (each a steady_timer on the io thread; a session that hits one counts in
// ServerStats::sessions_timed_out):
//   hello_timeout_ms  within this long of accept the client must prove it is
//                     one: with tokens, a successful Authenticate; without,
//                     a valid Subscribe or a Query of a known kind. An empty
//                     frame, an unknown body or a refused request does not
//                     count. Else one Error (DEADLINE_EXCEEDED), then close
//   write_timeout_ms  queued data that makes no progress into the socket for
//                     this long: closed at once (an Error could not get out)
//   idle_timeout_ms   optional (0: none), nothing received for this long:
//                     one Error (DEADLINE_EXCEEDED), then close. Off by
//                     default: a pure subscriber sends nothing after Subscribe
//   keepalive_*       TCP keepalive on every accepted socket, so the kernel
//                     finds peers that vanished (cable, power) even when
//                     nothing is queued for them
//
// Subscribe options (server/net/subscription.h), per subscriber: max_rate_hz
// (latest wins: only the newest pending frame waits for the next slot, the
// others count in frames_rate_limited; a frame is encoded for a subscriber
// only when its slot comes), an object filter (at most 256 names of at most
// 128 bytes, prepared once at Subscribe; more is INVALID_ARGUMENT naming the
// limit), by_id (frames carry
// ids, ObjectDescriptions go out on Subscribe and whenever a new object name
// appears) and udp_port (frames as datagrams; below). Each frame is
// serialised once per distinct (filter, by_id) and each subscriber appends its
// own stream_seq.
//
// The UDP stream (proto/README.md, "The UDP stream"; proto/datagram.h): one
// non-blocking UDP socket (server/net/udp_sender.h) on bind_address:udp_port,
// announced in Hello with a random 16-byte nonce per session (getrandom).
// The daemon sends datagrams only to an endpoint that proved it wants them:
// a UdpHandshake datagram carrying the session's nonce, from the TCP peer's
// own address, after authentication; the datagrams go to that exact source
// address and port, each carrying the nonce. It stops (and sends the frames
// over TCP instead) when the endpoint has sent no handshake for
// udp_lease_ms, when ICMP says it is unreachable, and while the session's
// TCP writes are stalled (the client stopped reading); at most
// udp_max_datagrams_per_s per session (more are dropped: a stream_seq gap).
// A Subscribe with udp_port gets its frames over TCP until the handshake
// arrives, so an old client (no handshake) still gets them. A full socket
// buffer drops a datagram. ServerStats counts the handshakes accepted
// (udp_handshakes) and refused (udp_handshakes_refused: an unknown nonce,
// another address, not yet authenticated) and the streams sent back to TCP
// by reason (udp_stopped_unreachable, _lease, _stalled: once per stall).
//
// ClockSync queries are answered with the io thread's receive and send times
// (CLOCK_MONOTONIC).
//
// Teardown is two-phase: Stop() closes the acceptor and every socket on the io
// thread and joins it (phase 1: no handler runs afterwards); the destructor
// then frees sessions and the io_context (phase 2).
//
//   PoseServer server(&service, {.port = 7700});
//   if (Status s = server.Start(); !s.ok()) return s;  // "127.0.0.1:7700: address already in use"
//   for (;;) server.Publish(tracker.NextFrame());
//   server.Stop();
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/net/pose_service.h"

namespace cvbar {

class PoseServer {
 public:
  struct Options {
    std::string bind_address = "127.0.0.1";    // IPv4 or IPv6 literal; "0.0.0.0": all interfaces
    int port = 7700;                           // 0: the OS picks a free port, see port()
    int max_clients = 64;                      // further connections get an Error and are closed
    size_t max_queued_frames = 8;              // per client; older PoseFrames are dropped
    size_t max_frame_bytes = size_t{1} << 20;  // largest frame sent or accepted (1 MiB)
    int linger_ms = 1000;  // how long a client that broke the protocol is drained before close
    // SO_SNDBUF per client, bytes (0: the OS default, which grows to MiBs).
    // Frames already in the kernel cannot be dropped, so this bounds how
    // stale a slow client's stream can get (64 KiB: ~100 frames of 8 objects).
    int send_buffer_bytes = 64 * 1024;
    // Threads that share a published frame's socket writes with the io
    // thread (SendPool), so the last of many subscribers waits less.
    int send_threads = 1;
    int hello_timeout_ms = 5000;  // accept -> the client's first message; > 0
    int write_timeout_ms = 2000;  // queued writes without progress; > 0
    int idle_timeout_ms = 0;      // nothing received; 0: no limit
    // TCP keepalive: first probe after keepalive_idle_s of silence, then every
    // keepalive_interval_s; keepalive_count unanswered probes drop the
    // connection (~16 s in all). keepalive_idle_s = 0: keepalive off.
    int keepalive_idle_s = 10;
    int keepalive_interval_s = 2;
    int keepalive_count = 3;
    // Token file (server/net/access.h), read by Start(). Empty: no tokens,
    // every client has the control role -- allowed only when bind_address is
    // a loopback address.
    std::string token_file = "";
    // The UDP socket, on bind_address: -1: the TCP port's number (any free
    // port when that is taken); 0: any free port; > 0: this port, or Start()
    // fails. Hello.udp_port says which.
    int udp_port = -1;
    // A UDP endpoint that sent no handshake for this long gets no more
    // datagrams (its frames go over TCP); clients renew every lease / 5.
    int udp_lease_ms = 5000;
    // Datagrams per second per session, at most (bursts of a tenth of it).
    double udp_max_datagrams_per_s = 2000;
    // INVALID_ARGUMENT naming the field ("pose_server.port: must be in [0, 65535], got -1").
    Status Check() const;
  };

  // `service` must outlive the server; it is called from the io thread only
  // (Teach's callback may come from any thread).
  PoseServer(PoseService* service, Options options);
  ~PoseServer();  // Stop(), then frees
  PoseServer(const PoseServer&) = delete;
  PoseServer& operator=(const PoseServer&) = delete;

  // Checks the options, binds, listens and starts the io thread.
  // INVALID_ARGUMENT: bad options or bind address, or a non-loopback
  // bind_address without token_file; the token file's errors (NOT_FOUND,
  // PERMISSION_DENIED, INVALID_ARGUMENT naming file:line); UNAVAILABLE:
  // "127.0.0.1:7700: address already in use" (and other bind/listen failures;
  // "UDP 127.0.0.1:7701: ..." for an explicit udp_port);
  // FAILED_PRECONDITION: already started. May be called again after Stop().
  Status Start();
  // The bound port (the chosen one when Options::port was 0); 0 before Start().
  int port() const;
  bool running() const;

  // Thread-safe, non-blocking. Sends `frame` to every subscribed client
  // (a Subscribe counts once the io thread has read it), as each one's
  // options ask. No-op when not running or nobody is subscribed; a frame that
  // does not fit max_frame_bytes is dropped with a warning.
  void Publish(const PoseFrame& frame);
  // Thread-safe, non-blocking. Pushes `world` to subscribed clients (a client
  // that has not yet received the previous snapshot gets only the newest) and
  // keeps it for clients that subscribe later. Snapshots published faster
  // than the io thread takes them replace each other: only the newest waits
  // (the others count in ServerStats::world_dropped). No-op when not running.
  void PublishWorld(const WorldSnapshot& world);

  // Closes every connection and joins the io thread. Idempotent. Must not be
  // called from a PoseService method (that runs on the io thread).
  void Stop();

  // Clients connected and in good standing (not being rejected or drained).
  size_t client_count() const;
  // PoseFrames dropped for slow clients since construction, all clients.
  uint64_t frames_dropped() const;
  // Thread-safe. The counters above, plus the sessions closed by a deadline
  // and those rejected (server full, broken framing), the publish queues'
  // drops and the UDP stream's handshakes and stops, since construction.
  ServerStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace cvbar
