// fuzz_client_decoder: a real PoseClient reading a hostile server.
//
// A raw loopback acceptor plays the server: per input it accepts one
// connection, writes the input's stream, half-closes and drains what the
// client sends until the client closes. Byte 0 picks which call the client
// makes first after Connect() and Subscribe() (its request id is 1, or 2
// after an Authenticate, so a seed Reply with that id reaches the matching
// result converter; Connect's clock burst is off); the rest of
// the calls follow in a fixed order. The client must never crash, and:
//   - every failed call names its problem (a non-empty message);
//   - once the server's bytes are used up the client reports the lost
//     connection (UNAVAILABLE, connected() false) within a few calls and
//     stays failed afterwards.
#include <poll.h>
#include <signal.h>

#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <string>
#include <thread>

#include "client/pose/pose_client.h"
#include "server/base/log.h"
#include "tests/fuzz/fuzz_util.h"

namespace cvbar::fuzz {
namespace {

struct Listener {
  int fd = -1;
  int port = 0;
};

Listener& TheListener() {
  static Listener l = [] {
    Listener l;
    l.fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    const int one = 1;
    ::setsockopt(l.fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    FUZZ_ASSERT(::bind(l.fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0 &&
                    ::listen(l.fd, 16) == 0,
                "cannot listen on loopback: errno %d", errno);
    socklen_t len = sizeof addr;
    ::getsockname(l.fd, reinterpret_cast<sockaddr*>(&addr), &len);
    l.port = ntohs(addr.sin_port);
    return l;
  }();
  return l;
}

// The fake server's side of one connection.
void Serve(int listen_fd, std::string stream) {
  pollfd p{listen_fd, POLLIN, 0};
  if (::poll(&p, 1, 2000) <= 0) return;  // the client never dialled
  const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC);
  if (fd < 0) return;
  ResetOnClose(fd);
  size_t sent = 0;
  while (sent < stream.size()) {
    const ssize_t n = ::send(fd, stream.data() + sent, stream.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the client closed (it gave up on a bad frame)
    sent += static_cast<size_t>(n);
  }
  ::shutdown(fd, SHUT_WR);
  char buf[4096];
  for (;;) {  // drain until the client closes, so it never sees a reset
    pollfd q{fd, POLLIN, 0};
    if (::poll(&q, 1, 2000) <= 0) break;
    if (::recv(fd, buf, sizeof buf, 0) <= 0) break;
  }
  ::close(fd);
}

void CheckFailure(const Status& s, const char* call) {
  if (!s.ok()) FUZZ_ASSERT(!s.message().empty(), "%s failed without a message", call);
}

// One call of the client, chosen by index.
Status Call(PoseClient& c, int which) {
  switch (which % 10) {
    case 0:
      return c.GetPose("head").status();
    case 1:
      return c.ListObjects().status();
    case 2:
      return c.GetStats().status();
    case 3:
      return c.GetWorld().status();
    case 4:
      return c.Teach(TeachRequest{0, 1, 2, 3, 4, "red"}).status();
    case 5:
      return c.SetParameter("filter.beta", "2").status();
    case 6:
      return c.ListParameters().status();
    case 7:
      return c.SyncClock(1);
    case 8:
      return c.SwapBarrier(SwapBarrierRequest{"cave", 7, 2, 0}).status();
    default:
      return c.NextFrame(0).status();
  }
}

}  // namespace
}  // namespace cvbar::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  ::signal(SIGPIPE, SIG_IGN);
  cvbar::SetLogSpec("error");
  cvbar::fuzz::TheListener();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cvbar;
  using namespace cvbar::fuzz;
  if (size == 0) return 0;
  const int first = data[0];
  Listener& l = TheListener();
  std::thread server(Serve, l.fd, std::string(reinterpret_cast<const char*>(data + 1), size - 1));

  PoseClient::Options o;
  o.port = l.port;
  o.connect_timeout_ms = 2000;
  o.query_timeout_ms = 2000;
  o.max_frame_bytes = 64 * 1024;
  o.token = "fuzz-token-0123456789";  // sent when the Hello says auth_required
  o.clock_sync_burst = 0;             // no exchanges on Connect: the chosen call is id 1
  o.clock_sync_interval_ms = 0;       // (unless the Hello asks for authentication)
  PoseClient client(o);
  Status s = client.Connect();
  CheckFailure(s, "Connect");
  if (s.ok()) {
    CheckFailure(client.Subscribe(), "Subscribe");
    // The chosen call, then the others in turn until the loss shows (each
    // success used up a Reply or a PoseFrame, so 64 calls are plenty).
    bool lost = false;
    for (int i = 0; i < 64 && !lost; ++i) {
      const Status r = Call(client, i == 0 ? first : i - 1);
      CheckFailure(r, "a query");
      lost = r.code() == StatusCode::kUnavailable && !client.connected();
    }
    FUZZ_ASSERT(lost, "the client did not notice the closed connection");
    const Status after = client.GetStats().status();
    FUZZ_ASSERT(!after.ok() && !client.connected(),
                "a call succeeded after the connection was lost");
  }
  client.Close();
  server.join();
  return 0;
}
