// RawClient: a cvbar.v1 client on a plain POSIX TCP socket, for what
// PoseClient would never send and for reading the wire exactly as sent.
// (Shared by pose_server_test.cc, access_test.cc and pose_stream_test.cc.)
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <optional>
#include <string_view>

#include "proto/framing.h"
#include "server/base/status.h"

namespace cvbar::nettest {

// A client on a plain POSIX socket, for what PoseClient would never send.
class RawClient {
 public:
  explicit RawClient(int port, int rcvbuf = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    CVBAR_CHECK(fd_ >= 0);
    if (rcvbuf > 0) ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    timeval tv{5, 0};  // no test waits forever
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    ::setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  }
  ~RawClient() { ::close(fd_); }

  bool connected() const { return connected_; }
  int fd() const { return fd_; }
  int local_port() const {
    sockaddr_in a{};
    socklen_t n = sizeof a;
    if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n) != 0) return -1;
    return ntohs(a.sin_port);
  }

  bool Send(std::string_view bytes) {
    while (!bytes.empty()) {
      const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL);
      if (n <= 0) return false;
      bytes.remove_prefix(static_cast<size_t>(n));
    }
    return true;
  }
  bool Send(const v1::Message& m) { return Send(*EncodeFrame(m)); }
  void ShutdownWrite() { ::shutdown(fd_, SHUT_WR); }

  // The next message; empty on end of stream (eof() true), timeout or a bad frame.
  std::optional<v1::Message> Read() {
    v1::Message m;
    for (;;) {
      Result<bool> r = decoder_.Next(&m);
      if (!r.ok()) return std::nullopt;
      if (*r) return m;
      char buf[65536];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n == 0) eof_ = true;
      if (n <= 0) return std::nullopt;
      decoder_.Feed(buf, static_cast<size_t>(n));
    }
  }
  // Reads until a message with this body arrives (skipping others).
  std::optional<v1::Message> ReadUntil(v1::Message::BodyCase body) {
    for (;;) {
      std::optional<v1::Message> m = Read();
      if (!m || m->body_case() == body) return m;
    }
  }
  bool eof() const { return eof_; }

 private:
  int fd_ = -1;
  bool connected_ = false;
  bool eof_ = false;
  FrameDecoder decoder_;
};

}  // namespace cvbar::nettest
