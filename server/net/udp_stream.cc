// The UDP stream (proto/README.md, "The UDP stream"; proto/datagram.h): the
// server's socket and its handshakes and ICMP errors (ServerCore), and per
// session the nonce, the proven endpoint and its lease, the datagram budget
// and the choice, frame by frame, of datagram or TCP (PoseSession).
#include <sys/random.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <string>
#include <utility>

#include "proto/datagram.h"
#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/session.h"
#include "server/net/subscription.h"

namespace cvbar::net_internal {

void PoseSession::SendFrame(const std::string& payload) {
  const std::string tail = StreamSeqTail(++stream_seq_);
  const Clock::time_point now = Clock::now();
  if (!UdpLive(now)) {
    EnqueueFrame(std::make_shared<const std::string>(FrameWithTail(payload, tail)));
    return;
  }
  if (!TakeUdpToken(now)) {  // over udp_max_datagrams_per_s: a gap in stream_seq
    ++core_->dropped;
    if (!udp_rate_logged_ && MayLog())
      CVBAR_LOG(kWarn, "net", "client %s%s: over %g datagrams/s; dropping datagrams", peer_.c_str(),
                NameSuffix().c_str(), core_->options.udp_max_datagrams_per_s);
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
  if (core_->udp.oversize() > oversize && now_ns - core_->udp_oversize_warned_ns > 1'000'000'000) {
    core_->udp_oversize_warned_ns = now_ns;
    CVBAR_LOG(kWarn, "net", "client %s%s: PoseFrame of %zu bytes is too large for a datagram",
              peer_.c_str(), NameSuffix().c_str(), datagram.size());
  }
}

void PoseSession::StartUdp(v1::Hello* hello) {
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

bool PoseSession::UdpLive(Clock::time_point now) {
  if (sub_.udp_port == 0 || !udp_to_) return false;
  if (now - udp_renewed_ > std::chrono::milliseconds(core_->options.udp_lease_ms)) {
    StopUdp("no UDP handshake within udp_lease_ms (" + std::to_string(core_->options.udp_lease_ms) +
                " ms)",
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

void PoseSession::StopUdp(const std::string& why, std::atomic<uint64_t>* counter) {
  if (!udp_to_) return;
  ++*counter;
  if (MayLog())
    CVBAR_LOG(kInfo, "net", "client %s%s: UDP stream to port %u stopped (%s); frames go over TCP",
              peer_.c_str(), NameSuffix().c_str(), static_cast<unsigned>(udp_to_->port()),
              why.c_str());
  udp_to_.reset();
}

bool PoseSession::TakeUdpToken(Clock::time_point now) {
  const double dt = std::chrono::duration<double>(now - udp_tokens_at_).count();
  udp_tokens_ = std::min(UdpBurst(), udp_tokens_ + dt * core_->options.udp_max_datagrams_per_s);
  udp_tokens_at_ = now;
  if (udp_tokens_ < 1) return false;
  udp_tokens_ -= 1;
  return true;
}

bool PoseSession::MayTakeUdpHandshake(const udp::endpoint& from) {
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

void PoseSession::TakeUdpHandshake(const udp::endpoint& from) {
  const Clock::time_point now = Clock::now();
  const bool fresh = !udp_to_ || *udp_to_ != from;
  udp_to_ = from;
  udp_renewed_ = now;
  if (TakeUdpToken(now)) core_->udp.Send(from, local_ip_, udp_handshake_);
  if (fresh && MayLog())
    CVBAR_LOG(kInfo, "net", "client %s%s: UDP stream to port %u", peer_.c_str(),
              NameSuffix().c_str(), static_cast<unsigned>(from.port()));
}

void PoseSession::OnUdpUnreachable(const udp::endpoint& to, int error) {
  if (udp_to_ && *udp_to_ == to)
    StopUdp(ErrorText(boost::system::error_code(error, boost::system::system_category())),
            &core_->udp_stopped_unreachable);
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

}  // namespace cvbar::net_internal
