#include "server/net/udp_sender.h"

#include <linux/errqueue.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <optional>

#include "proto/datagram.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

namespace asio = boost::asio;
using udp = asio::ip::udp;

// Datagrams (and ICMP errors) read per wake-up before the io thread turns to
// other work; the rest is read on the next turn.
constexpr int kMaxReadsPerTurn = 256;

std::string EndpointText(const udp::endpoint& ep) {
  const std::string addr = ep.address().to_string();
  return (ep.address().is_v6() ? "[" + addr + "]" : addr) + ":" + std::to_string(ep.port());
}

// An ICMP error that says nobody at that endpoint wants our datagrams.
bool IsUnreachable(int e) { return e == ECONNREFUSED || e == EHOSTUNREACH || e == ENETUNREACH; }

udp::endpoint FromSockaddr(const sockaddr_storage& ss, socklen_t len) {
  udp::endpoint ep;
  if (len > 0 && len <= ep.capacity()) {
    std::memcpy(ep.data(), &ss, len);
    ep.resize(len);
  }
  return ep;
}

// `msg`'s one control message: `info` at level/type (msg_control must have
// room for it).
template <typename Info>
void PutControl(msghdr* msg, int level, int type, const Info& info) {
  cmsghdr* c = static_cast<cmsghdr*>(msg->msg_control);
  c->cmsg_level = level;
  c->cmsg_type = type;
  c->cmsg_len = CMSG_LEN(sizeof info);
  std::memcpy(CMSG_DATA(c), &info, sizeof info);
  msg->msg_controllen = CMSG_SPACE(sizeof info);
}

}  // namespace

UdpSender::UdpSender(asio::io_context& io, size_t max_datagram_bytes)
    : socket_(io), max_bytes_(std::min(max_datagram_bytes, kMaxDatagramBytes)) {}

Status UdpSender::Open(const asio::ip::address& address, int port) {
  Close();
  const udp::endpoint at(address, static_cast<uint16_t>(port));
  boost::system::error_code ec;
  socket_.open(at.protocol(), ec);
  if (!ec) socket_.non_blocking(true, ec);
  if (!ec) socket_.bind(at, ec);
  const int fd = socket_.is_open() ? socket_.native_handle() : -1;
  const int one = 1;
  if (!ec) {
    // ICMP errors into the error queue, attributed to their destination.
    // A dual-stack IPv6 socket gets IPv4 errors through IP_RECVERR.
    bool ok = ::setsockopt(fd, SOL_IP, IP_RECVERR, &one, sizeof one) == 0 || address.is_v6();
    if (address.is_v6()) ok = ok && ::setsockopt(fd, SOL_IPV6, IPV6_RECVERR, &one, sizeof one) == 0;
    if (!ok) ec = boost::system::error_code(errno, boost::system::system_category());
  }
  if (ec) {
    std::string m = ec.message();
    if (!m.empty()) m[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(m[0])));
    Close();
    return Unavailable("UDP " + EndpointText(at) + ": " + m);
  }
  port_ = socket_.local_endpoint(ec).port();
  wildcard_ = address.is_unspecified();
  return OkStatus();
}

void UdpSender::StartReceiving(HandshakeFn on_handshake, UnreachableFn on_unreachable) {
  on_handshake_ = std::move(on_handshake);
  on_unreachable_ = std::move(on_unreachable);
  WaitReadable();
}

void UdpSender::WaitReadable() {
  if (!socket_.is_open()) return;
  // Readable also when only the error queue holds something (EPOLLERR).
  socket_.async_wait(udp::socket::wait_read, [this](const boost::system::error_code& ec) {
    if (!ec) OnReadable();
  });
}

void UdpSender::OnReadable() {
  if (!socket_.is_open()) return;
  int reads = 0;
  while (reads < kMaxReadsPerTurn && ReadErrorQueue()) ++reads;
  while (reads < kMaxReadsPerTurn && ReadDatagram()) ++reads;
  if (reads < kMaxReadsPerTurn) {
    WaitReadable();
  } else {  // more may be waiting: come back after the other handlers
    asio::post(socket_.get_executor(), [this] { OnReadable(); });
  }
}

bool UdpSender::ReadErrorQueue() {
  std::array<char, 512> control;
  std::array<char, 64> payload;  // the start of the datagram that failed (unused)
  sockaddr_storage to{};
  iovec iov{payload.data(), payload.size()};
  msghdr msg{};
  msg.msg_name = &to;
  msg.msg_namelen = sizeof to;
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control.data();
  msg.msg_controllen = control.size();
  if (::recvmsg(socket_.native_handle(), &msg, MSG_ERRQUEUE | MSG_DONTWAIT) < 0) return false;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    const bool recverr = (c->cmsg_level == SOL_IP && c->cmsg_type == IP_RECVERR) ||
                         (c->cmsg_level == SOL_IPV6 && c->cmsg_type == IPV6_RECVERR);
    if (!recverr || c->cmsg_len < CMSG_LEN(sizeof(sock_extended_err))) continue;
    sock_extended_err e;
    std::memcpy(&e, CMSG_DATA(c), sizeof e);
    const bool icmp = e.ee_origin == SO_EE_ORIGIN_ICMP || e.ee_origin == SO_EE_ORIGIN_ICMP6;
    if (!icmp || !IsUnreachable(static_cast<int>(e.ee_errno))) continue;
    ++unreachable_;
    if (on_unreachable_) on_unreachable_(FromSockaddr(to, msg.msg_namelen), e.ee_errno);
  }
  return true;
}

bool UdpSender::ReadDatagram() {
  std::array<char, kMaxUdpHandshakeBytes> buf;
  sockaddr_storage from{};
  socklen_t from_len = sizeof from;
  // MSG_TRUNC: the real length, so a longer datagram is recognised and dropped.
  const ssize_t n =
      ::recvfrom(socket_.native_handle(), buf.data(), buf.size(), MSG_DONTWAIT | MSG_TRUNC,
                 reinterpret_cast<sockaddr*>(&from), &from_len);
  if (n < 0) {
    // An ICMP error pending on the socket is reported once by any call;
    // its detail is in the error queue, read first.
    return IsUnreachable(errno);
  }
  std::optional<std::string> nonce;
  if (static_cast<size_t>(n) <= buf.size())
    nonce = ParseUdpHandshake(std::string_view(buf.data(), static_cast<size_t>(n)));
  if (!nonce || !on_handshake_) {
    ++ignored_;
    return true;
  }
  on_handshake_(*nonce, FromSockaddr(from, from_len));
  return true;
}

ssize_t UdpSender::SendOnce(const udp::endpoint& to, const asio::ip::address& from,
                            std::string_view datagram) {
  iovec iov{const_cast<char*>(datagram.data()), datagram.size()};
  msghdr msg{};
  msg.msg_name = const_cast<sockaddr*>(to.data());
  msg.msg_namelen = static_cast<socklen_t>(to.size());
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  alignas(cmsghdr) std::array<char, CMSG_SPACE(sizeof(in6_pktinfo))> control{};
  if (wildcard_ && !from.is_unspecified()) {
    msg.msg_control = control.data();
    if (from.is_v4()) {
      in_pktinfo info{};
      const auto bytes = from.to_v4().to_bytes();
      std::memcpy(&info.ipi_spec_dst, bytes.data(), bytes.size());
      PutControl(&msg, SOL_IP, IP_PKTINFO, info);
    } else {
      in6_pktinfo info{};
      const auto bytes = from.to_v6().to_bytes();
      std::memcpy(&info.ipi6_addr, bytes.data(), bytes.size());
      PutControl(&msg, SOL_IPV6, IPV6_PKTINFO, info);
    }
  }
  return ::sendmsg(socket_.native_handle(), &msg, MSG_DONTWAIT | MSG_NOSIGNAL);
}

bool UdpSender::Send(const udp::endpoint& to, const asio::ip::address& from,
                     std::string_view datagram) {
  if (datagram.size() > max_bytes_) {
    ++oversize_;
    return false;
  }
  if (!socket_.is_open()) {
    ++dropped_;
    return false;
  }
  ssize_t n = SendOnce(to, from, datagram);
  // An ICMP error for an earlier datagram (maybe to someone else) fails the
  // next call once; the error queue says whose it was. Try again.
  if (n < 0 && IsUnreachable(errno)) n = SendOnce(to, from, datagram);
  if (n < 0) {  // EAGAIN: buffer full; ...
    ++dropped_;
    return false;
  }
  ++sent_;
  return true;
}

void UdpSender::Close() {
  boost::system::error_code ec;
  socket_.close(ec);
  port_ = 0;
  wildcard_ = false;
}

}  // namespace cvbar
