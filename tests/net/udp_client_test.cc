// The UDP pose stream, PoseClient side against a real PoseServer: frames
// with stream_seq, loss counted from gaps, TCP when nobody answers the
// handshake, wildcard binds, IPv6, and forged datagrams from another port.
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

TEST_F(UdpStreamTest, ClientStreamDeliversFramesWithStreamSeq) {
  StartServer();
  PoseClient::Options o = Opts();
  o.udp = true;
  auto c = Subscribed(o);
  ASSERT_GT(c->udp_local_port(), 0);
  EXPECT_TRUE(c->stream_stats().udp_active);
  constexpr uint64_t kFrames = 50;
  for (uint64_t seq = 1; seq <= kFrames; ++seq) {
    server_->Publish(MakeFrame(seq));
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  PoseFrame last;
  ASSERT_TRUE(ReadUntilSeq(*c, kFrames, &last));
  EXPECT_EQ(last.objects.size(), 3u);
  const PoseClient::StreamStats s = c->stream_stats();
  EXPECT_EQ(s.frames_received + s.frames_lost, kFrames);
  EXPECT_EQ(s.udp_datagrams, s.frames_received);  // none came over TCP
  EXPECT_EQ(s.udp_fallbacks, 0u);
  EXPECT_EQ(s.udp_rejected, 0u);
  EXPECT_EQ(server_->stats().udp_datagrams, kFrames);
}

TEST_F(UdpStreamTest, DatagramsAlreadyQueuedAreTakenWithoutWaiting) {
  StartServer();
  PoseClient::Options o = Opts();
  o.udp = true;
  auto c = Subscribed(o);
  for (uint64_t seq = 1; seq <= 5; ++seq) server_->Publish(MakeFrame(seq));
  // On loopback a datagram is in the receiver's queue when sendto returns.
  ASSERT_TRUE(WaitUntil([&] { return server_->stats().udp_datagrams == 5; }));
  Result<PoseFrame> f = c->NextFrame(0);  // no waiting: only what is queued
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 5u);
}

TEST_F(UdpStreamTest, UdpLossIsCountedExactlyFromStreamSeqGaps) {
  StartServer();
  PoseClient::Options o = Opts();
  o.udp = true;
  o.drop_datagram_for_test = [](uint64_t stream_seq) {
    return stream_seq != 0 && stream_seq % 3 == 0;  // 0: the handshake's answer
  };
  auto c = Subscribed(o);
  constexpr uint64_t kFrames = 31;  // stream_seq 31 arrives; 3, 6, ..., 30 do not
  for (uint64_t seq = 1; seq <= kFrames; ++seq) {
    server_->Publish(MakeFrame(seq));
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  ASSERT_TRUE(ReadUntilSeq(*c, kFrames));
  const PoseClient::StreamStats s = c->stream_stats();
  EXPECT_EQ(s.frames_lost, 10u);
  EXPECT_EQ(s.frames_received, 21u);
  EXPECT_EQ(s.frames_stale, 0u);
}

TEST_F(UdpStreamTest, NoAnswerToTheHandshakeMeansTcp) {
  StartServer();
  PoseClient::Options o = Opts();
  o.udp = true;
  o.udp_fallback_ms = 200;
  o.drop_datagram_for_test = [](uint64_t) { return true; };  // a firewall eats them all
  auto c = Subscribed(o);
  const PoseClient::StreamStats s0 = c->stream_stats();
  EXPECT_EQ(s0.udp_fallbacks, 1u);  // Subscribe() waited, then fell back
  EXPECT_FALSE(s0.udp_active);
  PublishAndWitness(*c, 1, 3);
  const PoseClient::StreamStats s = c->stream_stats();
  EXPECT_EQ(s.udp_datagrams, 0u);
  EXPECT_GE(s.frames_received, 1u);
  EXPECT_EQ(server_->stats().udp_datagrams, 0u);
}

// Bound to 0.0.0.0, the daemon sends from the address the client's TCP
// connection reached (IP_PKTINFO), the only one the client reads from.
TEST_F(UdpStreamTest, WildcardBindSendsFromTheAddressTheClientReached) {
  testing_util::TempDir dir;
  PoseServer::Options so;
  so.bind_address = "0.0.0.0";
  so.token_file = TokenFile(dir);
  StartServer(so);
  PoseClient::Options o = Opts();
  o.udp = true;
  o.token = kToken;
  auto c = Subscribed(o);
  EXPECT_TRUE(c->stream_stats().udp_active);
  for (uint64_t seq = 1; seq <= 5; ++seq) server_->Publish(MakeFrame(seq));
  ASSERT_TRUE(ReadUntilSeq(*c, 5));
  EXPECT_GE(c->stream_stats().udp_datagrams, 1u);
  EXPECT_EQ(c->stream_stats().udp_fallbacks, 0u);
}

TEST_F(UdpStreamTest, StreamWorksOverIpv6Loopback) {
  {
    const int fd = ::socket(AF_INET6, SOCK_DGRAM, 0);
    sockaddr_in6 a{};
    a.sin6_family = AF_INET6;
    a.sin6_addr = in6addr_loopback;
    const bool ok = fd >= 0 && ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    if (fd >= 0) ::close(fd);
    if (!ok) GTEST_SKIP() << "no IPv6 loopback here";
  }
  PoseServer::Options so;
  so.bind_address = "::1";
  StartServer(so);
  PoseClient::Options o = Opts();
  o.host = "::1";
  o.udp = true;
  auto c = Subscribed(o);
  EXPECT_TRUE(c->stream_stats().udp_active);
  for (uint64_t seq = 1; seq <= 5; ++seq) server_->Publish(MakeFrame(seq));
  ASSERT_TRUE(ReadUntilSeq(*c, 5));
  EXPECT_GE(c->stream_stats().udp_datagrams, 1u);
}

// Item 4: datagrams from the daemon's address but another port are never
// read (the socket is connected to the daemon's UDP endpoint), whatever
// stream_seq they claim, and the real frames keep coming.
TEST_F(UdpStreamTest, ForgedDatagramFromAnotherPortIsNotShownAndRealFramesKeepComing) {
  StartServer();
  PoseClient::Options o = Opts();
  o.udp = true;
  auto c = Subscribed(o);
  UdpSocket forger;
  ASSERT_TRUE(forger.SendTo(c->udp_local_port(),
                            PoseDatagram(std::numeric_limits<uint64_t>::max(), 999'999, "")));
  ASSERT_TRUE(forger.SendTo(c->udp_local_port(), PoseDatagram(1, 999'998, "")));
  constexpr uint64_t kFrames = 30;
  int shown = 0;
  for (uint64_t seq = 1; seq <= kFrames; ++seq) {
    server_->Publish(MakeFrame(seq));
    Result<PoseFrame> f = c->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << "frame " << seq << ": " << f.status().ToString();
    EXPECT_LT(f->seq, 999'998u);
    ++shown;
  }
  EXPECT_EQ(shown, static_cast<int>(kFrames));
  EXPECT_EQ(c->stream_stats().udp_datagrams, kFrames);
}

}  // namespace
}  // namespace cvbar
