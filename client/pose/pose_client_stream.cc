// PoseClient's subscription: Subscribe (over TCP or with the UDP handshake),
// frames taken with their stream_seq accounting and by_id names, NextFrame,
// and the UDP receiver (the socket connected to the daemon's endpoint, nonce
// checks, handshake renewal, the fallback to TCP).
#include "client/pose/pose_client_impl.h"
#include "proto/convert.h"
#include "server/base/log.h"

namespace cvbar {
namespace {
namespace asio = boost::asio;
}  // namespace

Status PoseClient::Impl::SendSubscribe(bool udp) {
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

// Counts stream_seq gaps, stale and held frames (StreamSeqTracker); false
// for a frame not to show.
bool PoseClient::Impl::TakeStreamSeq(uint64_t seq) {
  if (seq == 0) return true;  // over TCP from an older server: no stream_seq
  const StreamSeqTracker::Verdict v = stream_seq.Take(seq);
  stream.frames_lost = stream_seq.lost();
  stream.frames_stale = stream_seq.stale() + stream_seq.held();
  stream.frames_resynced = stream_seq.resyncs();
  return v == StreamSeqTracker::kTaken;
}

void PoseClient::Impl::TakeFrame(v1::PoseFrame* f) {
  if (!TakeStreamSeq(f->stream_seq())) return;
  newest.Swap(f);
  ++frames_received;
  ++stream.frames_received;
}

void PoseClient::Impl::TakeDescriptions(const v1::ObjectDescriptions& d) {
  if (d.version() < descriptions_version) return;
  descriptions_version = d.version();
  id_names.clear();
  for (const auto& o : d.objects()) id_names[o.id()] = o.name();
}

// True when the newest frame carries an id no description has named yet.
bool PoseClient::Impl::NewestHasUnknownIds() const {
  for (const v1::ObjectPose& o : newest.objects())
    if (o.name().empty() && o.id() != 0 && !id_names.count(o.id())) return true;
  return false;
}

// The newest frame as plain structs, ids resolved to names.
PoseFrame PoseClient::Impl::NewestFrame() const {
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
void PoseClient::Impl::TakeDatagram(size_t n) {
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

std::chrono::milliseconds PoseClient::Impl::UdpRenewInterval() const {
  return std::chrono::milliseconds(std::max(udp_lease_ms / 5, 10));
}

// Sends the UdpHandshake when due: every kUdpHandshakeRetryMs until the
// daemon answered, then every lease / 5 (a lost renewal is resent then).
void PoseClient::Impl::MaybeSendUdpHandshake() {
  if (!udp_handshake_at || !usock.is_open() || Clock::now() < *udp_handshake_at) return;
  boost::system::error_code ec;  // a full buffer or an ICMP error: the next one
  usock.send(asio::buffer(udp_handshake), 0, ec);
  udp_handshake_at = Clock::now() + (udp_acked ? UdpRenewInterval()
                                               : std::chrono::milliseconds(kUdpHandshakeRetryMs));
}

void PoseClient::Impl::CloseUdp() {
  boost::system::error_code ec;
  if (usock.is_open()) usock.close(ec);
  udp_fallback_at.reset();
  udp_handshake_at.reset();
  udp_acked = false;
}

void PoseClient::Impl::DrainUdp() {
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
Status PoseClient::Impl::OpenUdp() {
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
Status PoseClient::Impl::MaybeFallBackToTcp() {
  if (!udp_fallback_at || Clock::now() < *udp_fallback_at || !connected) return OkStatus();
  CVBAR_LOG(kWarn, "net", "no UDP datagram from %s within %d ms; streaming over TCP", where.c_str(),
            options.udp_fallback_ms);
  ++stream.udp_fallbacks;
  return SendSubscribe(/*udp=*/false);
}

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
  const Impl::Clock::time_point deadline = Impl::DeadlineAfter(timeout_ms < 0 ? 0 : timeout_ms);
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
                        Impl::DeadlineAfter(d.options.query_timeout_ms));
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

PoseClient::StreamStats PoseClient::stream_stats() const { return impl_->stream; }

int PoseClient::udp_local_port() const {
  if (!impl_->usock.is_open()) return 0;
  boost::system::error_code ec;
  const Impl::udp::endpoint ep = impl_->usock.local_endpoint(ec);
  return ec ? 0 : ep.port();
}

}  // namespace cvbar
