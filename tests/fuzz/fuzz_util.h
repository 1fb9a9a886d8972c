// Helpers shared by the libFuzzer targets in tests/fuzz.
//
// FUZZ_ASSERT(cond, fmt, ...) states an invariant of the code under test: when
// it fails, the target prints one line naming it and aborts, which libFuzzer
// reports as a crash and saves the input (crash-<sha1>). Sanitizer reports
// (ASan, UBSan without recovery) end the run the same way.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "proto/cvbar.pb.h"

#define FUZZ_ASSERT(cond, ...)                                                                \
  do {                                                                                        \
    if (!(cond)) {                                                                            \
      std::fprintf(stderr, "fuzz invariant failed (%s:%d): %s: ", __FILE__, __LINE__, #cond); \
      std::fprintf(stderr, __VA_ARGS__);                                                      \
      std::fputc('\n', stderr);                                                               \
      std::abort();                                                                           \
    }                                                                                         \
  } while (0)

namespace cvbar::fuzz {

// Serialisation with sorted map keys, so two equal messages give equal bytes
// (plain SerializeAsString orders a map by its hash table).
inline std::string DeterministicBytes(const google::protobuf::Message& m) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream stream(&out);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    m.SerializeToCodedStream(&coded);
  }
  return out;
}

// A blocking TCP socket connected to 127.0.0.1:port, -1 on failure.
inline int ConnectLoopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0) return fd;
  // A signal (libFuzzer's timeout alarm) can interrupt connect(); the
  // connection then goes on in the background (connect(2), EINTR): wait for
  // it and take its result from SO_ERROR instead of failing the input.
  if (errno == EINTR) {
    pollfd p{fd, POLLOUT, 0};
    int ready;
    do {
      ready = ::poll(&p, 1, 5000);
    } while (ready < 0 && errno == EINTR);
    int err = ETIMEDOUT;
    socklen_t len = sizeof err;
    if (ready == 1 && ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) == 0 && err == 0)
      return fd;
    errno = err;
  }
  ::close(fd);
  return -1;
}

// Makes close() send a reset instead of FIN: no TIME_WAIT is left behind, so
// thousands of connections a second do not exhaust loopback ports.
inline void ResetOnClose(int fd) {
  const linger l{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
}

// Writes `input` on a fresh connection, half-closes, reads until EOF or the
// deadline (50 ms). Returns what the server sent.
inline std::string ExchangeBytes(
    int port, const uint8_t* data, size_t size,
    std::chrono::milliseconds deadline = std::chrono::milliseconds(50)) {
  const int fd = ConnectLoopback(port);
  FUZZ_ASSERT(fd >= 0, "cannot connect to the server: errno %d", errno);
  ResetOnClose(fd);
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
  std::string received;
  size_t sent = 0;
  bool shut = false;
  const auto end = std::chrono::steady_clock::now() + deadline;
  for (;;) {
    if (sent == size && !shut) {
      ::shutdown(fd, SHUT_WR);
      shut = true;
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, static_cast<short>(POLLIN | (shut ? 0 : POLLOUT)), 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    if (p.revents & POLLOUT) {
      const ssize_t n = ::send(fd, data + sent, size - sent, MSG_NOSIGNAL);
      if (n > 0)
        sent += static_cast<size_t>(n);
      else if (errno != EAGAIN && errno != EWOULDBLOCK)
        shut = true;  // the server reset us (it dropped the session): read what came
    }
    if (p.revents & (POLLIN | POLLHUP | POLLERR)) {
      char buf[16384];
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n > 0)
        received.append(buf, static_cast<size_t>(n));
      else if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK))
        break;  // the server closed
    }
  }
  ::close(fd);
  return received;
}

}  // namespace cvbar::fuzz
