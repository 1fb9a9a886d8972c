#include "server/net/udp_sender.h"

#include <algorithm>

#include "server/base/log.h"

namespace cvbar {

namespace asio = boost::asio;
using udp = asio::ip::udp;

UdpSender::UdpSender(asio::io_context& io, size_t max_datagram_bytes)
    : v4_(io), v6_(io), max_bytes_(std::min(max_datagram_bytes, kMaxDatagramBytes)) {}

bool UdpSender::Open(udp::socket& s, const udp& protocol) {
  if (s.is_open()) return true;
  boost::system::error_code ec;
  s.open(protocol, ec);
  if (!ec) s.non_blocking(true, ec);
  if (ec) {
    CVBAR_LOG(kWarn, "net", "cannot open a UDP socket: %s", ec.message().c_str());
    boost::system::error_code ig;
    s.close(ig);
    return false;
  }
  return true;
}

bool UdpSender::Send(const udp::endpoint& to, std::string_view datagram) {
  if (datagram.size() > max_bytes_) {
    ++oversize_;
    return false;
  }
  udp::socket& s = to.address().is_v6() ? v6_ : v4_;
  if (!Open(s, to.protocol())) {
    ++dropped_;
    return false;
  }
  boost::system::error_code ec;
  s.send_to(asio::buffer(datagram.data(), datagram.size()), to, 0, ec);
  if (ec) {  // would_block: buffer full; ECONNREFUSED from an earlier ICMP; ...
    ++dropped_;
    return false;
  }
  ++sent_;
  return true;
}

void UdpSender::Close() {
  boost::system::error_code ec;
  v4_.close(ec);
  v6_.close(ec);
}

}  // namespace cvbar
