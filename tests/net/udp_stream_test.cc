// The UDP pose stream end to end (issue 16 items 3 and 4): the daemon sends
// datagrams only to an endpoint that proved it wants them (a UdpHandshake
// carrying the session's nonce), stops on ICMP port unreachable, a lapsed
// lease or its datagram budget; the client reads datagrams only from the
// daemon's exact UDP endpoint and with its session's nonce, and follows a
// jumped stream_seq instead of freezing. A real PoseServer, PoseClient and
// raw sockets on loopback; a FakeDaemon where a test must send datagrams
// from the daemon's own endpoint. No assertion depends on how fast the
// machine is.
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

namespace cvbar {
namespace {

using nettest::MakeFrame;
using nettest::RawClient;
using nettest::StreamFixture;
using nettest::WaitUntil;

// 127.0.0.1:port (`host`: another loopback address, 127.0.0.<host>).
sockaddr_in Loopback(int port, uint8_t host = 1) {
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

std::string PoseDatagram(uint64_t stream_seq, uint64_t seq, std::string_view nonce) {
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

// ---------------------------------------------------------------- daemon side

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

// A token file with one read token, kToken.
constexpr const char* kToken = "0123456789abcdef0123";
std::string TokenFile(const testing_util::TempDir& dir) {
  const std::string tokens = dir / "tokens";
  std::FILE* f = std::fopen(tokens.c_str(), "w");
  CVBAR_CHECK(f != nullptr);
  std::fprintf(f, "read %s displays\n", kToken);
  std::fclose(f);
  ::chmod(tokens.c_str(), 0600);
  return tokens;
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

// ---------------------------------------------------------------- PoseClient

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

// ---------------------------------------------------------------- FakeDaemon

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
