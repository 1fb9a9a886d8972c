// The UDP datagrams of cvbar.v1 (proto/README.md, "The UDP stream"), both
// sides: their format, their checks, and the receiver's reading of
// stream_seq. Pure functions and one small class: no sockets here.
//
// A datagram is one serialised Message (no length prefix) that carries
// Message.udp_nonce -- the session's 16 random bytes from Hello.udp_nonce --
// and one body:
//   udp_handshake  client -> daemon's UDP port, from the socket that will
//                  receive: "this endpoint wants the stream"; the daemon
//                  answers each one it accepts with the same bytes (the ack)
//   pose_frame     daemon -> client, stream_seq >= 1, only to an endpoint
//                  that proved itself with a handshake
// A receiver drops, unread, any datagram whose nonce is not its session's:
// an off-path sender cannot guess 128 random bits, so it can neither start a
// stream towards someone else nor inject poses. (An on-path one can read the
// nonce from the TCP stream, which is not encrypted either: server/net/README.md,
// Security model.)
//
// Why a tail: the daemon serialises a frame once for all subscribers and
// appends, per subscriber, StreamSeqTail (subscription.h) and UdpNonceTail:
// protobuf merges repeated occurrences of a message field and keeps the last
// value of a scalar one, so `frame + seq tail + nonce tail` parses as the
// frame with this subscriber's stream_seq and nonce.
//
// StreamSeqTracker: stream_seq counts the frames sent to one subscriber, 1,
// 2, 3, ... A frame a little ahead is taken (the gap counts as lost), one a
// little behind (or repeated) is stale and ignored. A frame more than
// kResyncWindow away either way is held, not shown: only kResyncFrames such
// frames in a row, in order, make the tracker resynchronise to them. So one
// wild stream_seq (2^64 - 1) neither shows nor freezes the stream, and a
// sequence that really moved is followed within a few frames.
//
//   StreamSeqTracker seq;
//   if (ParseDaemonDatagram(bytes, nonce, &m) == DatagramKind::kPoseFrame &&
//       seq.Take(m.pose_frame().stream_seq()) == StreamSeqTracker::kTaken) Show(m);
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "proto/cvbar.pb.h"

namespace cvbar {

constexpr size_t kUdpNonceBytes = 16;
// A handshake is 20 bytes; anything longer is not one (and is not parsed).
constexpr size_t kMaxUdpHandshakeBytes = 64;

// Bytes to append to a serialised Message to set its udp_nonce (`nonce`
// must be kUdpNonceBytes long).
std::string UdpNonceTail(std::string_view nonce);
// A complete handshake datagram: Message{udp_handshake, udp_nonce}.
std::string UdpHandshakeDatagram(std::string_view nonce);
// Equal length and bytes, in time independent of where they differ.
bool NonceEquals(std::string_view a, std::string_view b);

// Daemon side: the nonce of a client's handshake datagram; nullopt for
// anything else (longer than kMaxUdpHandshakeBytes, not a Message, another
// body, a nonce that is not kUdpNonceBytes long).
std::optional<std::string> ParseUdpHandshake(std::string_view datagram);

enum class DatagramKind {
  kRejected,      // unparseable, wrong or missing nonce, another body, stream_seq 0
  kHandshakeAck,  // the daemon accepted our handshake
  kPoseFrame,     // *m holds a pose_frame with stream_seq >= 1
};
// Client side: parses a datagram from the daemon into *m and checks it
// carries `nonce`. Never fails otherwise; kRejected leaves *m unspecified.
DatagramKind ParseDaemonDatagram(std::string_view datagram, std::string_view nonce, v1::Message* m);

class StreamSeqTracker {
 public:
  // Further than this from the last taken stream_seq (either way): held.
  static constexpr uint64_t kResyncWindow = uint64_t{1} << 16;
  // Held frames in a row, each at most kResyncWindow after the previous,
  // that make the tracker take the last of them and follow their sequence.
  static constexpr int kResyncFrames = 3;

  enum Verdict { kTaken, kStale, kHeld };
  // stream_seq >= 1 (0 is "no stream_seq", the caller's case). The first
  // frame after construction or Reset() is always taken.
  Verdict Take(uint64_t stream_seq);
  void Reset() { *this = StreamSeqTracker(); }

  uint64_t last() const { return last_; }        // 0: none taken yet
  uint64_t lost() const { return lost_; }        // gaps within the window
  uint64_t stale() const { return stale_; }      // late or repeated
  uint64_t held() const { return held_; }        // out of the window, not (yet) followed
  uint64_t resyncs() const { return resyncs_; }  // times the sequence was re-found

 private:
  uint64_t last_ = 0;
  uint64_t run_last_ = 0;  // the newest held frame of the current run
  int run_ = 0;            // held frames in that run
  uint64_t lost_ = 0, stale_ = 0, held_ = 0, resyncs_ = 0;
};

}  // namespace cvbar
