// The UDP datagram format and checks of proto/datagram.h, and the
// receiver's stream_seq rule (StreamSeqTracker), without sockets.
#include "proto/datagram.h"

#include <gtest/gtest.h>

#include <limits>
#include <string>

namespace cvbar {
namespace {

const std::string kNonce = "0123456789abcdef";

std::string Frame(uint64_t stream_seq, const std::string& nonce) {
  v1::Message m;
  m.mutable_pose_frame()->set_seq(7);
  m.mutable_pose_frame()->set_stream_seq(stream_seq);
  if (!nonce.empty()) m.set_udp_nonce(nonce);
  return m.SerializeAsString();
}

TEST(Datagram, HandshakeRoundTripsAndOnlyAHandshakeParses) {
  const std::string h = UdpHandshakeDatagram(kNonce);
  EXPECT_EQ(h.size(), 20u);
  EXPECT_EQ(ParseUdpHandshake(h), kNonce);
  EXPECT_FALSE(ParseUdpHandshake(Frame(1, kNonce)).has_value());  // another body
  EXPECT_FALSE(ParseUdpHandshake(UdpHandshakeDatagram("short")).has_value());
  EXPECT_FALSE(ParseUdpHandshake(h + std::string(kMaxUdpHandshakeBytes, '\0')).has_value());
  EXPECT_FALSE(ParseUdpHandshake("\xff\xff\xff").has_value());
}

TEST(Datagram, DaemonDatagramNeedsTheNonceAndAStreamSeq) {
  v1::Message m;
  EXPECT_EQ(ParseDaemonDatagram(Frame(3, kNonce), kNonce, &m), DatagramKind::kPoseFrame);
  EXPECT_EQ(m.pose_frame().stream_seq(), 3u);
  EXPECT_EQ(ParseDaemonDatagram(UdpHandshakeDatagram(kNonce), kNonce, &m),
            DatagramKind::kHandshakeAck);
  EXPECT_EQ(ParseDaemonDatagram(Frame(3, ""), kNonce, &m), DatagramKind::kRejected);
  EXPECT_EQ(ParseDaemonDatagram(Frame(3, "fedcba9876543210"), kNonce, &m), DatagramKind::kRejected);
  EXPECT_EQ(ParseDaemonDatagram(Frame(0, kNonce), kNonce, &m), DatagramKind::kRejected);
  EXPECT_EQ(ParseDaemonDatagram("\xff", kNonce, &m), DatagramKind::kRejected);
}

TEST(Datagram, TailsSetStreamSeqAndNonceOnASharedEncoding) {
  // What the daemon sends: frame bytes (with another stream_seq and nonce),
  // then this subscriber's tails; the last value wins.
  v1::Message tail;
  tail.mutable_pose_frame()->set_stream_seq(42);
  const std::string d =
      Frame(1, "fedcba9876543210") + tail.SerializeAsString() + UdpNonceTail(kNonce);
  v1::Message m;
  ASSERT_EQ(ParseDaemonDatagram(d, kNonce, &m), DatagramKind::kPoseFrame);
  EXPECT_EQ(m.pose_frame().stream_seq(), 42u);
  EXPECT_EQ(m.pose_frame().seq(), 7u);
}

TEST(Datagram, NonceEqualsComparesLengthAndBytes) {
  EXPECT_TRUE(NonceEquals(kNonce, kNonce));
  EXPECT_FALSE(NonceEquals(kNonce, kNonce.substr(1)));
  EXPECT_FALSE(NonceEquals(kNonce, "0123456789abcdeF"));
}

TEST(StreamSeqTracker, CountsGapsAndIgnoresLateOrRepeatedFrames) {
  StreamSeqTracker t;
  EXPECT_EQ(t.Take(1), StreamSeqTracker::kTaken);
  EXPECT_EQ(t.Take(4), StreamSeqTracker::kTaken);  // 2, 3 lost
  EXPECT_EQ(t.Take(3), StreamSeqTracker::kStale);  // late
  EXPECT_EQ(t.Take(4), StreamSeqTracker::kStale);  // repeated
  EXPECT_EQ(t.Take(5), StreamSeqTracker::kTaken);
  EXPECT_EQ(t.lost(), 2u);
  EXPECT_EQ(t.stale(), 2u);
  EXPECT_EQ(t.last(), 5u);
}

TEST(StreamSeqTracker, OneWildStreamSeqNeitherShowsNorFreezes) {
  StreamSeqTracker t;
  ASSERT_EQ(t.Take(10), StreamSeqTracker::kTaken);
  EXPECT_EQ(t.Take(std::numeric_limits<uint64_t>::max()), StreamSeqTracker::kHeld);
  for (uint64_t s = 11; s < 20; ++s) EXPECT_EQ(t.Take(s), StreamSeqTracker::kTaken) << s;
  EXPECT_EQ(t.held(), 1u);
  EXPECT_EQ(t.resyncs(), 0u);
  EXPECT_EQ(t.lost(), 9u);  // 1..9, before the first frame taken
}

TEST(StreamSeqTracker, FollowsASequenceThatReallyMovedAfterAFewFrames) {
  StreamSeqTracker t;
  ASSERT_EQ(t.Take(std::numeric_limits<uint64_t>::max() - 5),
            StreamSeqTracker::kTaken);  // bogus first
  EXPECT_EQ(t.Take(1), StreamSeqTracker::kHeld);
  EXPECT_EQ(t.Take(2), StreamSeqTracker::kHeld);
  EXPECT_EQ(t.Take(3), StreamSeqTracker::kTaken);  // kResyncFrames in a row, in order
  EXPECT_EQ(t.Take(4), StreamSeqTracker::kTaken);
  EXPECT_EQ(t.resyncs(), 1u);
  // Out of order candidates do not add up.
  StreamSeqTracker u;
  ASSERT_EQ(u.Take(1), StreamSeqTracker::kTaken);
  EXPECT_EQ(u.Take(1'000'000), StreamSeqTracker::kHeld);
  EXPECT_EQ(u.Take(900'000), StreamSeqTracker::kHeld);  // behind the run: a new run
  EXPECT_EQ(u.Take(2), StreamSeqTracker::kTaken);
  EXPECT_EQ(u.Take(1'000'001), StreamSeqTracker::kHeld);
  EXPECT_EQ(u.last(), 2u);
}

}  // namespace
}  // namespace cvbar
