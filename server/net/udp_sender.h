// UdpSender: the PoseServer's one UDP socket, bound to the TCP server's
// address and a known port (Hello.udp_port), for subscribers that take their
// PoseFrames as datagrams (Subscribe.udp_port; proto/README.md, "The UDP
// stream"; the datagram format is proto/datagram.h).
//
// Both directions go through this one socket, on the io thread only:
//   - it reads clients' UdpHandshake datagrams and hands each well-formed
//     one to on_handshake(nonce, source endpoint); everything else that
//     arrives is dropped unread (counted in ignored()). The server decides
//     whether the nonce belongs to a session and the source may have it;
//   - it reads ICMP errors (IP_RECVERR / IPV6_RECVERR: port, host or network
//     unreachable) for datagrams it sent and hands each to
//     on_unreachable(destination, errno), so the server stops sending to a
//     port that closed;
//   - Send() never blocks: the socket is non-blocking, and a datagram that
//     finds the socket buffer full is dropped (dropped()), like a datagram
//     lost on the wire -- the receiver sees the gap in stream_seq. A
//     datagram above max_datagram_bytes is refused (oversize()).
// Bound to a wildcard address (0.0.0.0, ::), Send() sets the source address
// (IP_PKTINFO / IPV6_PKTINFO) to the one the client's TCP connection reached,
// because the client accepts datagrams from that exact address and port only.
//
//   UdpSender udp(io, 65507);
//   // On failure: "UDP 127.0.0.1:7700: address already in use".
//   if (Status s = udp.Open(address, 7700); !s.ok()) return s;
//   udp.StartReceiving(on_handshake, on_unreachable);
//   udp.Send(client_endpoint, tcp_local_address, datagram);
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
// clang-format off
#include <utility>  // before Asio: its awaitable.hpp uses std::exchange unincluded
#include <boost/asio.hpp>
// clang-format on

#include "server/base/status.h"

namespace cvbar {

class UdpSender {
 public:
  // 65507: the largest UDP payload over IPv4.
  static constexpr size_t kMaxDatagramBytes = 65507;
  using Endpoint = boost::asio::ip::udp::endpoint;
  using HandshakeFn = std::function<void(const std::string& nonce, const Endpoint& from)>;
  using UnreachableFn = std::function<void(const Endpoint& to, int error)>;

  UdpSender(boost::asio::io_context& io, size_t max_datagram_bytes);
  // Binds `address`:`port` (0: any free port). UNAVAILABLE naming the
  // endpoint: "UDP 127.0.0.1:7700: address already in use". Closes a socket
  // opened before.
  Status Open(const boost::asio::ip::address& address, int port);
  // Starts reading the socket (io thread); the callbacks run on the io
  // thread and may call Send(). No-op when not open.
  void StartReceiving(HandshakeFn on_handshake, UnreachableFn on_unreachable);
  bool is_open() const { return socket_.is_open(); }
  int port() const { return port_; }  // the bound port; 0 when not open

  // True when the datagram went to the kernel. `from`: the source address
  // to use when the socket is bound to a wildcard address (ignored
  // otherwise, and when unspecified).
  bool Send(const Endpoint& to, const boost::asio::ip::address& from, std::string_view datagram);
  void Close();

  uint64_t sent() const { return sent_; }
  uint64_t dropped() const { return dropped_; }          // buffer full or send error
  uint64_t oversize() const { return oversize_; }        // refused: too large
  uint64_t ignored() const { return ignored_; }          // received, not a handshake
  uint64_t unreachable() const { return unreachable_; }  // ICMP errors read

 private:
  void WaitReadable();
  void OnReadable();
  bool ReadErrorQueue();  // false when it is empty
  bool ReadDatagram();    // false when nothing is left to read
  ssize_t SendOnce(const Endpoint& to, const boost::asio::ip::address& from,
                   std::string_view datagram);

  boost::asio::ip::udp::socket socket_;
  size_t max_bytes_;
  int port_ = 0;
  bool wildcard_ = false;  // bound to 0.0.0.0 or ::
  HandshakeFn on_handshake_;
  UnreachableFn on_unreachable_;
  uint64_t sent_ = 0, dropped_ = 0, oversize_ = 0, ignored_ = 0, unreachable_ = 0;
};

}  // namespace cvbar
