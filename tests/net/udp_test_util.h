// Helpers of the UDP stream tests (udp_stream_test, udp_client_test,
// udp_fake_daemon_test): loopback addresses, a plain UDP socket, pose
// datagrams as the daemon sends them, a token file, and the fixture that
// runs a PoseServer with raw sessions that subscribe and handshake.
#pragma once

#include <gtest/gtest.h>
#include <poll.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "client/pose/pose_client.h"
#include "proto/convert.h"
#include "proto/datagram.h"
#include "server/net/pose_server.h"
#include "tests/net/raw_client.h"
#include "tests/net/stream_fixture.h"
#include "tests/proto/fake_pose_service.h"
#include "tests/temp_dir.h"

namespace cvbar::nettest {

// 127.0.0.1:port (`host`: another loopback address, 127.0.0.<host>).
inline sockaddr_in Loopback(int port, uint8_t host = 1) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl((INADDR_LOOPBACK & ~0xffu) | host);
  return a;
}

// A loopback UDP socket on a free port, bound to 127.0.0.<host>.
class UdpSocket {
 public:
  explicit UdpSocket(uint8_t host = 1) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    CVBAR_CHECK(fd_ >= 0);
    sockaddr_in a = Loopback(0, host);
    CVBAR_CHECK(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
    socklen_t n = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n);
    port_ = ntohs(a.sin_port);
  }
  ~UdpSocket() { Close(); }
  void Close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  int port() const { return port_; }
  int fd() const { return fd_; }
  bool SendTo(int port, std::string_view bytes) const {
    const sockaddr_in to = Loopback(port);
    return ::sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to),
                    sizeof to) == static_cast<ssize_t>(bytes.size());
  }
  // The next datagram within timeout_ms (0: only one already queued), and
  // its source port.
  std::optional<std::string> Receive(int timeout_ms, int* from_port = nullptr) const {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return std::nullopt;
    char buf[65536];
    sockaddr_in from{};
    socklen_t n = sizeof from;
    const ssize_t k =
        ::recvfrom(fd_, buf, sizeof buf, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &n);
    if (k < 0) return std::nullopt;
    if (from_port) *from_port = ntohs(from.sin_port);
    return std::string(buf, static_cast<size_t>(k));
  }

 private:
  int fd_ = -1;
  int port_ = 0;
};

inline std::string PoseDatagram(uint64_t stream_seq, uint64_t seq, std::string_view nonce) {
  v1::Message m;
  ToProto(MakeFrame(seq), m.mutable_pose_frame());
  m.mutable_pose_frame()->set_stream_seq(stream_seq);
  if (!nonce.empty()) m.set_udp_nonce(std::string(nonce));
  return m.SerializeAsString();
}

class UdpStreamTest : public StreamFixture {
 protected:
  // Publishes seq first..last; a TCP subscriber (`witness`) has them all
  // afterwards, so every session has been offered them.
  void PublishAndWitness(PoseClient& witness, uint64_t first, uint64_t last) {
    for (uint64_t seq = first; seq <= last; ++seq) server_->Publish(MakeFrame(seq));
    ASSERT_TRUE(ReadUntilSeq(witness, last));
  }

  // A raw session: Hello read (its UDP fields in hello_), Subscribe with
  // `udp_port` seen by the server.
  void RawSubscribe(RawClient& raw, int udp_port) {
    ASSERT_TRUE(raw.connected());
    std::optional<v1::Message> hello = raw.Read();
    ASSERT_TRUE(hello && hello->has_hello());
    hello_ = hello->hello();
    v1::Message m;
    m.mutable_subscribe()->set_client_name("raw-udp");
    m.mutable_subscribe()->set_udp_port(static_cast<uint32_t>(udp_port));
    v1::Message q;
    q.mutable_query()->set_request_id(1);
    q.mutable_query()->mutable_list_objects();
    ASSERT_TRUE(raw.Send(m) && raw.Send(q));
    ASSERT_TRUE(raw.ReadUntil(v1::Message::kReply).has_value());
  }
  // Sends the handshake from `from` and waits for the daemon's answer.
  bool Handshake(const UdpSocket& from, std::string_view nonce) {
    if (!from.SendTo(static_cast<int>(hello_.udp_port()), UdpHandshakeDatagram(nonce)))
      return false;
    int port = 0;
    std::optional<std::string> ack = from.Receive(5000, &port);
    return ack && *ack == UdpHandshakeDatagram(nonce) &&
           port == static_cast<int>(hello_.udp_port());
  }

  v1::Hello hello_;
};

// A token file with one read token, kToken.
inline constexpr const char* kToken = "0123456789abcdef0123";
inline std::string TokenFile(const testing_util::TempDir& dir) {
  const std::string tokens = dir / "tokens";
  std::FILE* f = std::fopen(tokens.c_str(), "w");
  CVBAR_CHECK(f != nullptr);
  std::fprintf(f, "read %s displays\n", kToken);
  std::fclose(f);
  ::chmod(tokens.c_str(), 0600);
  return tokens;
}

}  // namespace cvbar::nettest
