// PoseClient's transport: the io_context run with a deadline, sending a
// frame, the read loop every call waits in (WaitFor, which also runs the due
// chores), non-blocking drains, and the dispatch of each message the server
// sends (Process).
#include "client/pose/pose_client_impl.h"
#include "proto/convert.h"

namespace cvbar {
namespace {
namespace asio = boost::asio;
}  // namespace

// Runs the io_context until `done` or the deadline; on timeout `cancel` is
// called and the aborted handler is run to completion. True when done.
bool PoseClient::Impl::RunUntil(const bool& done, Clock::time_point deadline,
                                const std::function<void()>& cancel) {
  io.restart();
  io.run_until(deadline);
  if (!done) {
    cancel();
    io.restart();
    io.run();
  }
  return done;
}

// Reads (both sockets) until `ready()` or the deadline. Meanwhile sends the
// periodic ClockSync and falls back from UDP to TCP when no datagram came.
Status PoseClient::Impl::WaitFor(const std::function<bool()>& ready, Clock::time_point deadline) {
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
    if (s.code() == StatusCode::kDeadlineExceeded && until < deadline) continue;  // a chore is due
    CVBAR_RETURN_IF_ERROR(s);
  }
  return OkStatus();
}

Status PoseClient::Impl::Send(const v1::Message& m, Clock::time_point deadline) {
  Result<std::string> frame = EncodeFrame(m, options.max_frame_bytes);
  if (!frame.ok()) return frame.status();
  bool done = false;
  boost::system::error_code ec;
  asio::async_write(socket, asio::buffer(*frame), [&](const boost::system::error_code& e, size_t) {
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

// Handles every complete frame in the decoder.
Status PoseClient::Impl::Process() {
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
Status PoseClient::Impl::Drain() {
  if (!connected) return lost_reason.ok() ? Unavailable("not connected to " + where) : lost_reason;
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
Status PoseClient::Impl::ReadOnce(Clock::time_point deadline) {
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

Status PoseClient::Impl::ReadTcpOnce(Clock::time_point deadline) {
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

}  // namespace cvbar
