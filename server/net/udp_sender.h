// UdpSender: the PoseServer's one UDP socket per address family, for
// subscribers that asked for their PoseFrames as datagrams (Subscribe.udp_port).
//
// Used on the io thread only. Sends never block: the socket is non-blocking,
// and a datagram that finds the socket buffer full is dropped (counted in
// dropped()), like a datagram lost on the wire -- the receiver sees the gap in
// stream_seq. A datagram above max_datagram_bytes is refused (oversize()).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
// clang-format off
#include <utility>  // before Asio: its awaitable.hpp uses std::exchange unincluded
#include <boost/asio.hpp>
// clang-format on

namespace cvbar {

class UdpSender {
 public:
  // 65507: the largest UDP payload over IPv4.
  static constexpr size_t kMaxDatagramBytes = 65507;

  UdpSender(boost::asio::io_context& io, size_t max_datagram_bytes);
  // True when the datagram went to the kernel. The socket for the
  // endpoint's family is opened on first use.
  bool Send(const boost::asio::ip::udp::endpoint& to, std::string_view datagram);
  void Close();

  uint64_t sent() const { return sent_; }
  uint64_t dropped() const { return dropped_; }    // buffer full or send error
  uint64_t oversize() const { return oversize_; }  // refused: too large

 private:
  bool Open(boost::asio::ip::udp::socket& s, const boost::asio::ip::udp& protocol);

  boost::asio::ip::udp::socket v4_, v6_;
  size_t max_bytes_;
  uint64_t sent_ = 0, dropped_ = 0, oversize_ = 0;
};

}  // namespace cvbar
