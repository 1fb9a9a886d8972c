// fuzz_udp_datagram: the UDP datagram decoders of both sides
// (proto/datagram.h) and the receiver's stream_seq rule, on hostile bytes.
//
// The input is a sequence of datagrams, each a 2-byte little-endian length
// and that many bytes (a short last one takes what is left). The session's
// nonce is kNonce (the seed corpus uses it too). Per datagram:
//   - ParseUdpHandshake (daemon side) accepts only a handshake whose nonce
//     is kUdpNonceBytes long, and re-encoding that nonce parses back to it;
//   - ParseDaemonDatagram (client side) runs on the bytes as they are, with
//     kNonce's tail appended (so the fuzzer gets past the nonce check) and
//     with another nonce's tail appended: an accepted datagram carries
//     kNonce, a pose frame has stream_seq >= 1, and a whole Message followed
//     by the other nonce's tail is never accepted;
//   - accepted pose frames go through one StreamSeqTracker, whose verdicts
//     must match its state (taken: last() is that stream_seq; else last()
//     unchanged).
// Then a well-behaved stream, starting at a stream_seq taken from the input,
// must be followed: one of its first kResyncFrames frames is taken, and
// every frame after it -- no input freezes the stream.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "proto/datagram.h"
#include "tests/fuzz/fuzz_util.h"

namespace cvbar::fuzz {
namespace {

const std::string& Nonce() {
  static const std::string n = [] {
    std::string s;
    for (size_t i = 0; i < kUdpNonceBytes; ++i) s.push_back(static_cast<char>(i));
    return s;
  }();
  return n;
}

const std::string& OtherNonce() {
  static const std::string n = [] {
    std::string s = Nonce();
    s[5] = static_cast<char>(s[5] ^ 0x80);
    return s;
  }();
  return n;
}

void CheckHandshake(std::string_view d) {
  std::optional<std::string> nonce = ParseUdpHandshake(d);
  if (!nonce) return;
  FUZZ_ASSERT(nonce->size() == kUdpNonceBytes, "handshake nonce of %zu bytes", nonce->size());
  FUZZ_ASSERT(d.size() <= kMaxUdpHandshakeBytes, "handshake of %zu bytes", d.size());
  std::optional<std::string> again = ParseUdpHandshake(UdpHandshakeDatagram(*nonce));
  FUZZ_ASSERT(again && *again == *nonce, "a handshake does not survive re-encoding");
}

void Track(StreamSeqTracker& t, uint64_t seq) {
  const uint64_t before = t.last();
  const StreamSeqTracker::Verdict v = t.Take(seq);
  if (v == StreamSeqTracker::kTaken)
    FUZZ_ASSERT(t.last() == seq, "taken, but last() is %llu, not %llu",
                static_cast<unsigned long long>(t.last()), static_cast<unsigned long long>(seq));
  else
    FUZZ_ASSERT(t.last() == before, "not taken, but last() moved");
}

void CheckDaemonDatagram(const std::string& d, StreamSeqTracker& t) {
  v1::Message m;
  const DatagramKind kind = ParseDaemonDatagram(d, Nonce(), &m);
  if (kind == DatagramKind::kRejected) return;
  FUZZ_ASSERT(m.udp_nonce() == Nonce(), "accepted a datagram with another nonce");
  if (kind == DatagramKind::kPoseFrame) {
    FUZZ_ASSERT(m.has_pose_frame() && m.pose_frame().stream_seq() >= 1,
                "accepted a pose datagram without stream_seq");
    Track(t, m.pose_frame().stream_seq());
  } else {
    FUZZ_ASSERT(m.has_udp_handshake(), "an ack that is not a handshake");
  }
}

}  // namespace
}  // namespace cvbar::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);  // invalid UTF-8 in strings is expected here
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cvbar;
  using namespace cvbar::fuzz;
  StreamSeqTracker tracker;
  const std::string nonce_tail = UdpNonceTail(Nonce());
  const std::string other_tail = UdpNonceTail(OtherNonce());
  uint64_t base = 1;
  if (size >= 8) std::memcpy(&base, data, 8);
  size_t at = 0;
  for (int n = 0; at < size && n < 256; ++n) {
    size_t len = size - at;
    if (len >= 2) {
      len = std::min<size_t>(data[at] | (size_t{data[at + 1]} << 8), size - at - 2);
      at += 2;
    }
    const std::string d(reinterpret_cast<const char*>(data + at), len);
    at += len;
    CheckHandshake(d);
    CheckDaemonDatagram(d, tracker);
    CheckDaemonDatagram(d + nonce_tail, tracker);
    v1::Message m;  // (when d is a whole Message, so that the tail is a field of its own)
    if (m.ParseFromString(d))
      FUZZ_ASSERT(ParseDaemonDatagram(d + other_tail, Nonce(), &m) == DatagramKind::kRejected,
                  "accepted a datagram whose last nonce is another session's");
  }
  // No input freezes the stream: a stream from `base` on is followed within
  // kResyncFrames frames (one that starts a little behind the last taken
  // frame is late, rightly ignored: it starts after that frame instead).
  const uint64_t last = tracker.last();
  if (last != 0 && base <= last && last - base <= StreamSeqTracker::kResyncWindow) base = last + 1;
  if (base == 0) base = 1;
  const uint64_t frames = StreamSeqTracker::kResyncFrames + 2;
  if (base + frames < base) return 0;  // would wrap around 2^64
  uint64_t first_taken = frames;
  for (uint64_t i = 0; i < frames; ++i) {
    const StreamSeqTracker::Verdict v = tracker.Take(base + i);
    if (first_taken < i)
      FUZZ_ASSERT(v == StreamSeqTracker::kTaken, "the stream froze again after being followed");
    if (v == StreamSeqTracker::kTaken && first_taken == frames) first_taken = i;
  }
  FUZZ_ASSERT(first_taken < static_cast<uint64_t>(StreamSeqTracker::kResyncFrames),
              "a well-behaved stream was not followed within %d frames",
              StreamSeqTracker::kResyncFrames);
  return 0;
}
