// The UDP pose stream, PoseClient side against a FakeDaemon that sends
// datagrams from the daemon's own endpoint: the session nonce, held and
// followed stream_seq jumps, late and duplicate datagrams, by-id frames
// before their descriptions, and handshake renewal within the lease.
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
#include "tests/net/udp_test_util.h"
#include "tests/proto/fake_pose_service.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using namespace nettest;  // the fixtures and helpers of tests/net

// Plays the daemon where a test must send datagrams from its exact UDP
// endpoint: a TCP listener that sends one Hello offering UDP (and then
// reads and ignores what the client sends), and a UDP socket that answers
// handshakes carrying its nonce and remembers where they came from.
class FakeDaemon {
 public:
  explicit FakeDaemon(uint32_t lease_ms = 5000) : lease_ms_(lease_ms) {
    listen_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a = Loopback(0);
    CVBAR_CHECK(::bind(listen_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
                ::listen(listen_, 4) == 0);
    socklen_t n = sizeof a;
    ::getsockname(listen_, reinterpret_cast<sockaddr*>(&a), &n);
    port_ = ntohs(a.sin_port);
    for (size_t i = 0; i < kUdpNonceBytes; ++i) nonce_.push_back(static_cast<char>(0x40 + 7 * i));
    thread_ = std::thread([this] { Run(); });
  }
  ~FakeDaemon() {
    stop_ = true;
    thread_.join();
    if (tcp_ >= 0) ::close(tcp_);
    ::close(listen_);
  }
  int port() const { return port_; }
  const std::string& nonce() const { return nonce_; }
  int handshakes() const { return handshakes_; }
  PoseClient::Options ClientOptions() const {
    PoseClient::Options o{.host = "127.0.0.1", .port = port_, .client_name = "fake-test"};
    o.udp = true;
    o.clock_sync_burst = 0;  // the fake answers no queries
    o.clock_sync_interval_ms = 0;
    o.udp_fallback_ms = 60'000;
    return o;
  }
  bool SendTcp(const v1::Message& m) {
    if (!WaitUntil([&] { return tcp_ >= 0; })) return false;
    const std::string bytes = *EncodeFrame(m);
    return ::send(tcp_, bytes.data(), bytes.size(), MSG_NOSIGNAL) ==
           static_cast<ssize_t>(bytes.size());
  }
  // From the daemon's UDP endpoint to the client's (once it shook hands).
  bool SendDatagram(std::string_view bytes) {
    if (!WaitUntil([&] { return handshakes_ > 0; })) return false;
    std::lock_guard<std::mutex> lock(mu_);
    return udp_.SendTo(client_port_, bytes);
  }

 private:
  void Run() {
    while (!stop_ && tcp_ < 0) {
      pollfd p{listen_, POLLIN, 0};
      if (::poll(&p, 1, 20) <= 0) continue;
      const int fd = ::accept(listen_, nullptr, nullptr);
      v1::Message m;
      v1::Hello* h = m.mutable_hello();
      h->set_protocol_version(1);
      h->set_udp_available(true);
      h->set_udp_port(static_cast<uint32_t>(udp_.port()));
      h->set_udp_nonce(nonce_);
      h->set_udp_lease_ms(lease_ms_);
      const std::string bytes = *EncodeFrame(m);
      ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
      tcp_ = fd;
    }
    while (!stop_) {
      pollfd p[2] = {{tcp_, POLLIN, 0}, {udp_.fd(), POLLIN, 0}};
      if (::poll(p, 2, 20) <= 0) continue;
      char buf[4096];
      if (p[0].revents && ::recv(tcp_, buf, sizeof buf, MSG_DONTWAIT) == 0) return;
      if (p[1].revents) {
        sockaddr_in from{};
        socklen_t n = sizeof from;
        const ssize_t k = ::recvfrom(udp_.fd(), buf, sizeof buf, MSG_DONTWAIT,
                                     reinterpret_cast<sockaddr*>(&from), &n);
        std::optional<std::string> nonce =
            k > 0 ? ParseUdpHandshake(std::string_view(buf, static_cast<size_t>(k))) : std::nullopt;
        if (nonce && *nonce == nonce_) {
          std::lock_guard<std::mutex> lock(mu_);
          client_port_ = ntohs(from.sin_port);
          udp_.SendTo(client_port_, UdpHandshakeDatagram(nonce_));
          ++handshakes_;
        }
      }
    }
  }

  uint32_t lease_ms_;
  int listen_ = -1;
  int port_ = 0;
  std::atomic<int> tcp_{-1};
  UdpSocket udp_;
  std::string nonce_;
  std::mutex mu_;
  int client_port_ = 0;
  std::atomic<int> handshakes_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

std::unique_ptr<PoseClient> SubscribedToFake(const FakeDaemon& d) {
  auto c = std::make_unique<PoseClient>(d.ClientOptions());
  EXPECT_TRUE(c->Connect().ok());
  EXPECT_TRUE(c->Subscribe().ok());
  EXPECT_TRUE(c->stream_stats().udp_active);
  return c;
}

// Item 4: even from the daemon's exact endpoint, a datagram without the
// session's nonce is dropped unread.
TEST(UdpStreamFakeDaemonTest, DatagramWithoutTheSessionNonceIsDroppedUnread) {
  FakeDaemon d;
  auto c = SubscribedToFake(d);
  std::string wrong = d.nonce();
  wrong.back() = static_cast<char>(wrong.back() ^ 0x55);
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(std::numeric_limits<uint64_t>::max(), 999, wrong)));
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(1, 998, "")));
  for (uint64_t seq = 1; seq <= 5; ++seq) {
    ASSERT_TRUE(d.SendDatagram(PoseDatagram(seq, seq, d.nonce())));
    Result<PoseFrame> f = c->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_EQ(f->seq, seq);
  }
  const PoseClient::StreamStats s = c->stream_stats();
  EXPECT_EQ(s.udp_rejected, 2u);
  EXPECT_EQ(s.frames_received, 5u);
}

// Item 4: one stream_seq far ahead is held, not shown, and does not freeze
// the stream; a sequence that really jumped is followed after a few frames.
TEST(UdpStreamFakeDaemonTest, FarStreamSeqIsHeldAndARealJumpIsFollowed) {
  FakeDaemon d;
  auto c = SubscribedToFake(d);
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(1, 1, d.nonce())));
  ASSERT_EQ(c->NextFrame(5000)->seq, 1u);
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(std::numeric_limits<uint64_t>::max(), 999, d.nonce())));
  for (uint64_t seq = 2; seq <= 10; ++seq) {
    ASSERT_TRUE(d.SendDatagram(PoseDatagram(seq, seq, d.nonce())));
    Result<PoseFrame> f = c->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << "frame " << seq << ": " << f.status().ToString();
    EXPECT_EQ(f->seq, seq);
  }
  // The daemon's numbering moves on by 10^9 (say, a bug): followed on the
  // kResyncFrames-th frame in order.
  constexpr uint64_t kJump = 1'000'000'000;
  for (uint64_t i = 0; i < StreamSeqTracker::kResyncFrames; ++i)
    ASSERT_TRUE(d.SendDatagram(PoseDatagram(kJump + i, 100 + i, d.nonce())));
  Result<PoseFrame> f = c->NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 100u + StreamSeqTracker::kResyncFrames - 1);
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(kJump + 3, 200, d.nonce())));
  EXPECT_EQ(c->NextFrame(5000)->seq, 200u);
  const PoseClient::StreamStats s = c->stream_stats();
  EXPECT_EQ(s.frames_resynced, 1u);
  EXPECT_EQ(s.frames_lost, 0u);
}

TEST(UdpStreamFakeDaemonTest, LateAndDuplicateDatagramsAreIgnored) {
  FakeDaemon d;
  auto c = SubscribedToFake(d);
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(5, 105, d.nonce())));
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(3, 103, d.nonce())));  // late
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(5, 205, d.nonce())));  // duplicate
  ASSERT_TRUE(d.SendDatagram(PoseDatagram(6, 106, d.nonce())));
  PoseFrame last;
  for (int i = 0; i < 10 && last.seq != 106; ++i) {
    Result<PoseFrame> f = c->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    last = *f;
  }
  EXPECT_EQ(last.seq, 106u);
  const PoseClient::StreamStats s = c->stream_stats();
  EXPECT_EQ(s.frames_received, 2u);
  EXPECT_EQ(s.frames_stale, 2u);
  EXPECT_EQ(s.frames_lost, 4u);  // 1..4 never came (3 came too late to count)
}

// A datagram can overtake the descriptions (TCP) sent before it: the client
// waits for them rather than hand out an unnamed object.
TEST(UdpStreamFakeDaemonTest, ByIdDatagramBeforeItsDescriptionsStillResolvesToNames) {
  FakeDaemon d;
  PoseClient::Options o = d.ClientOptions();
  o.by_id = true;
  o.query_timeout_ms = 10'000;  // the bound on the wait for descriptions
  PoseClient c(o);
  ASSERT_TRUE(c.Connect().ok());
  ASSERT_TRUE(c.Subscribe().ok());
  v1::Message m;
  v1::PoseFrame* f = m.mutable_pose_frame();
  f->set_seq(1);
  f->set_stream_seq(1);
  f->add_objects()->set_id(3);
  m.set_udp_nonce(d.nonce());
  ASSERT_TRUE(d.SendDatagram(m.SerializeAsString()));
  std::thread later([&] {  // the descriptions come later (ordering only)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    v1::Message desc;
    v1::ObjectDescription* o3 = desc.mutable_descriptions()->add_objects();
    o3->set_id(3);
    o3->set_name("obj0");
    desc.mutable_descriptions()->set_version(1);
    d.SendTcp(desc);
  });
  Result<PoseFrame> got = c.NextFrame(5000);
  later.join();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ASSERT_EQ(got->objects.size(), 1u);
  EXPECT_EQ(got->objects[0].name, "obj0");
}

TEST(UdpStreamFakeDaemonTest, ClientRenewsItsHandshakeWithinTheLease) {
  FakeDaemon d(/*lease_ms=*/100);  // renew every 20 ms
  auto c = SubscribedToFake(d);
  const int first = d.handshakes();
  ASSERT_GE(first, 1);
  // Waiting for frames that do not come: the renewals go out meanwhile.
  EXPECT_FALSE(c->NextFrame(200).ok());
  EXPECT_GE(d.handshakes(), first + 2);
}

}  // namespace
}  // namespace cvbar
