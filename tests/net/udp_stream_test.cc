// The UDP pose stream, daemon side (issue 16 items 3 and 4): the daemon sends
// datagrams only to an endpoint that proved it wants them (a UdpHandshake
// carrying the session's nonce), and stops on ICMP port unreachable, a lapsed
// lease or its datagram budget. A real PoseServer and raw sockets on
// loopback; no assertion depends on how fast the machine is.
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

TEST_F(UdpStreamTest, HelloOffersThePortAndARandomNoncePerSession) {
  StartServer();
  RawClient a(server_->port()), b(server_->port());
  std::optional<v1::Message> ha = a.Read(), hb = b.Read();
  ASSERT_TRUE(ha && hb);
  EXPECT_TRUE(ha->hello().udp_available());
  EXPECT_EQ(ha->hello().udp_port(), static_cast<uint32_t>(server_->port()));  // -1: same number
  EXPECT_EQ(ha->hello().udp_lease_ms(), 5000u);
  EXPECT_EQ(ha->hello().udp_nonce().size(), kUdpNonceBytes);
  EXPECT_NE(ha->hello().udp_nonce(), hb->hello().udp_nonce());
}

// Item 3: a Subscribe naming a UDP port that never sent anything.
TEST_F(UdpStreamTest, SilentUdpPortReceivesNothingAndFramesGoOverTcp) {
  StartServer();
  auto witness = Subscribed(Opts());
  UdpSocket silent;
  RawClient raw(server_->port());
  RawSubscribe(raw, silent.port());
  PublishAndWitness(*witness, 1, 20);
  EXPECT_FALSE(silent.Receive(0).has_value());
  EXPECT_EQ(server_->stats().udp_datagrams, 0u);
  EXPECT_EQ(server_->stats().udp_handshakes, 0u);
  EXPECT_TRUE(raw.ReadUntil(v1::Message::kPoseFrame).has_value());  // over TCP instead
}

TEST_F(UdpStreamTest, HandshakeStartsTheStreamToItsExactSourceWithTheNonce) {
  StartServer();
  auto witness = Subscribed(Opts());
  UdpSocket named, prover, stranger;
  RawClient raw(server_->port());
  RawSubscribe(raw, named.port());
  // A wrong nonce is not answered and starts nothing.
  std::string wrong = hello_.udp_nonce();
  wrong[0] = static_cast<char>(wrong[0] ^ 1);
  ASSERT_TRUE(stranger.SendTo(static_cast<int>(hello_.udp_port()), UdpHandshakeDatagram(wrong)));
  ASSERT_TRUE(Handshake(prover, hello_.udp_nonce()));
  PublishAndWitness(*witness, 1, 5);
  EXPECT_FALSE(named.Receive(0).has_value());
  EXPECT_FALSE(stranger.Receive(0).has_value());
  for (uint64_t seq = 1; seq <= 5; ++seq) {
    int port = 0;
    std::optional<std::string> d = prover.Receive(5000, &port);
    ASSERT_TRUE(d.has_value());
    EXPECT_EQ(port, static_cast<int>(hello_.udp_port()));
    v1::Message m;
    ASSERT_EQ(ParseDaemonDatagram(*d, hello_.udp_nonce(), &m), DatagramKind::kPoseFrame);
    EXPECT_EQ(m.pose_frame().seq(), seq);
    EXPECT_EQ(m.pose_frame().stream_seq(), seq);
  }
  const ServerStats st = server_->stats();
  EXPECT_EQ(st.udp_datagrams, 5u);
  // The stranger's datagram was queued first (loopback), so it was read first.
  EXPECT_EQ(st.udp_handshakes, 1u);
  EXPECT_EQ(st.udp_handshakes_refused, 1u);
  EXPECT_EQ(st.udp_stopped_unreachable + st.udp_stopped_lease + st.udp_stopped_stalled, 0u);
}

// The session's nonce, but from an address other than its TCP peer's
// (127.0.0.2; the TCP connection is from 127.0.0.1): refused, counted, no
// datagram goes there, and the frames go over TCP.
TEST_F(UdpStreamTest, HandshakeFromAnotherAddressIsRefusedAndCounted) {
  StartServer();
  auto witness = Subscribed(Opts());
  UdpSocket elsewhere(/*host=*/2);
  RawClient raw(server_->port());
  RawSubscribe(raw, elsewhere.port());
  ASSERT_TRUE(elsewhere.SendTo(static_cast<int>(hello_.udp_port()),
                               UdpHandshakeDatagram(hello_.udp_nonce())));
  ASSERT_TRUE(WaitUntil([&] { return server_->stats().udp_handshakes_refused == 1; }));
  PublishAndWitness(*witness, 1, 3);
  EXPECT_FALSE(elsewhere.Receive(0).has_value());  // neither the answer nor a frame
  EXPECT_EQ(server_->stats().udp_handshakes, 0u);
  EXPECT_EQ(server_->stats().udp_datagrams, 0u);
  EXPECT_TRUE(raw.ReadUntil(v1::Message::kPoseFrame).has_value());
}

TEST_F(UdpStreamTest, HandshakeBeforeAuthenticationIsIgnored) {
  testing_util::TempDir dir;
  PoseServer::Options o;
  o.token_file = TokenFile(dir);
  StartServer(o);
  RawClient raw(server_->port());
  std::optional<v1::Message> hello = raw.Read();
  ASSERT_TRUE(hello && hello->hello().auth_required());
  hello_ = hello->hello();
  UdpSocket u;
  ASSERT_TRUE(
      u.SendTo(static_cast<int>(hello_.udp_port()), UdpHandshakeDatagram(hello_.udp_nonce())));
  // Not authenticated (yet): refused, no answer.
  ASSERT_TRUE(WaitUntil([&] { return server_->stats().udp_handshakes_refused == 1; }));
  EXPECT_FALSE(u.Receive(0).has_value());
  EXPECT_EQ(server_->stats().udp_handshakes, 0u);
  v1::Message q;
  q.mutable_query()->set_request_id(1);
  q.mutable_query()->mutable_authenticate()->set_token(kToken);
  ASSERT_TRUE(raw.Send(q));
  ASSERT_TRUE(raw.ReadUntil(v1::Message::kReply).has_value());
  EXPECT_TRUE(Handshake(u, hello_.udp_nonce()));  // now it is
  EXPECT_EQ(server_->stats().udp_handshakes, 1u);
  EXPECT_EQ(server_->stats().udp_handshakes_refused, 1u);
}

// Item 3: the port closes (ICMP port unreachable): the daemon stops sending.
TEST_F(UdpStreamTest, IcmpPortUnreachableStopsTheDatagrams) {
  PoseServer::Options o;
  o.udp_lease_ms = 600'000;  // only the ICMP error can stop it here
  StartServer(o);
  auto witness = Subscribed(Opts());
  auto prover = std::make_unique<UdpSocket>();
  RawClient raw(server_->port());
  RawSubscribe(raw, prover->port());
  ASSERT_TRUE(Handshake(*prover, hello_.udp_nonce()));
  PublishAndWitness(*witness, 1, 1);
  ASSERT_TRUE(prover->Receive(5000).has_value());
  prover.reset();  // closed: the next datagram draws an ICMP port unreachable
  std::atomic<bool> stop{false};
  std::thread publisher([&] {
    for (uint64_t seq = 2; !stop; ++seq) {
      server_->Publish(MakeFrame(seq));
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  // The daemon noticed and sends this session's frames over TCP now.
  std::optional<v1::Message> f = raw.ReadUntil(v1::Message::kPoseFrame);
  stop = true;
  publisher.join();
  ASSERT_TRUE(f.has_value()) << "still sending datagrams to a closed port";
  EXPECT_EQ(server_->stats().udp_stopped_unreachable, 1u);  // once: the endpoint is forgotten
  EXPECT_EQ(server_->stats().udp_stopped_lease, 0u);
  const uint64_t sent = server_->stats().udp_datagrams;
  EXPECT_GE(sent, 1u);
  PoseFrame last;
  ASSERT_TRUE(witness->NextFrame(5000).ok());
  for (uint64_t seq = 1000; seq < 1020; ++seq) server_->Publish(MakeFrame(seq));
  ASSERT_TRUE(ReadUntilSeq(*witness, 1019, &last));
  EXPECT_EQ(server_->stats().udp_datagrams, sent);
}

TEST_F(UdpStreamTest, EndpointWithoutRenewalLosesTheStreamAfterTheLease) {
  PoseServer::Options o;
  o.udp_lease_ms = 200;
  StartServer(o);
  auto witness = Subscribed(Opts());
  UdpSocket prover;
  RawClient raw(server_->port());
  RawSubscribe(raw, prover.port());
  EXPECT_EQ(hello_.udp_lease_ms(), 200u);
  ASSERT_TRUE(Handshake(prover, hello_.udp_nonce()));
  PublishAndWitness(*witness, 1, 1);
  ASSERT_TRUE(prover.Receive(5000).has_value());
  std::this_thread::sleep_for(std::chrono::milliseconds(400));  // no renewal
  PublishAndWitness(*witness, 2, 2);
  EXPECT_FALSE(prover.Receive(0).has_value());
  std::optional<v1::Message> f = raw.ReadUntil(v1::Message::kPoseFrame);
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->pose_frame().seq(), 2u);
  EXPECT_EQ(server_->stats().udp_stopped_lease, 1u);
  EXPECT_EQ(server_->stats().udp_stopped_unreachable, 0u);
  // A renewal brings the stream back.
  ASSERT_TRUE(Handshake(prover, hello_.udp_nonce()));
  PublishAndWitness(*witness, 3, 3);
  EXPECT_TRUE(prover.Receive(5000).has_value());
  EXPECT_EQ(server_->stats().udp_handshakes, 2u);
  EXPECT_EQ(server_->stats().udp_stopped_lease, 1u);
}

TEST_F(UdpStreamTest, DatagramsPerSessionAreBounded) {
  PoseServer::Options o;
  o.udp_max_datagrams_per_s = 20;  // bursts of 2
  StartServer(o);
  auto witness = Subscribed(Opts());
  UdpSocket prover;
  RawClient raw(server_->port());
  RawSubscribe(raw, prover.port());
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(Handshake(prover, hello_.udp_nonce()));  // takes one of the burst
  PublishAndWitness(*witness, 1, 200);
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const uint64_t sent = server_->stats().udp_datagrams;
  EXPECT_GE(sent, 1u);
  EXPECT_LE(static_cast<double>(sent), 2 + 20 * elapsed_s);
}

// Item 3: a session whose TCP side stopped reading gets no datagrams (its
// frames join its bounded TCP queue until write_timeout_ms closes it).
TEST_F(UdpStreamTest, SessionThatStoppedReadingTcpGetsNoDatagrams) {
  PoseServer::Options o;
  o.send_buffer_bytes = 4096;
  o.write_timeout_ms = 60'000;  // stays stalled for the whole test
  StartServer(o);
  auto witness = Subscribed(Opts());
  UdpSocket prover;
  RawClient raw(server_->port(), /*rcvbuf=*/4096);
  RawSubscribe(raw, prover.port());
  ASSERT_TRUE(Handshake(prover, hello_.udp_nonce()));
  PublishAndWitness(*witness, 1, 1);
  ASSERT_TRUE(prover.Receive(5000).has_value());
  // ~600 KB of world to a client that never reads: its TCP writes stall.
  WorldSnapshot world;
  world.version = 1;
  for (int i = 0; i < 6000; ++i) {
    WorldNode n;
    n.name = "node-" + std::to_string(i) + std::string(80, 'x');
    n.kind = "virtual";
    n.mesh = "mesh.obj";
    world.nodes.push_back(n);
  }
  server_->PublishWorld(world);  // queued before the next frames (one io thread, in order)
  PublishAndWitness(*witness, 2, 20);
  EXPECT_FALSE(prover.Receive(0).has_value());
  const ServerStats st = server_->stats();
  EXPECT_EQ(st.udp_datagrams, 1u);
  EXPECT_EQ(st.udp_stopped_stalled, 1u);  // one stall, however many frames it diverted
  EXPECT_EQ(st.udp_stopped_unreachable + st.udp_stopped_lease, 0u);
}

}  // namespace
}  // namespace cvbar
