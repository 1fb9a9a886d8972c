#include "proto/datagram.h"

namespace cvbar {

std::string UdpNonceTail(std::string_view nonce) {
  v1::Message m;
  m.set_udp_nonce(std::string(nonce));
  return m.SerializeAsString();
}

std::string UdpHandshakeDatagram(std::string_view nonce) {
  v1::Message m;
  m.mutable_udp_handshake();
  m.set_udp_nonce(std::string(nonce));
  return m.SerializeAsString();
}

bool NonceEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i)
    diff |= static_cast<unsigned char>(a[i]) ^ static_cast<unsigned char>(b[i]);
  return diff == 0;
}

std::optional<std::string> ParseUdpHandshake(std::string_view datagram) {
  if (datagram.size() > kMaxUdpHandshakeBytes) return std::nullopt;
  v1::Message m;
  if (!m.ParseFromArray(datagram.data(), static_cast<int>(datagram.size())) ||
      m.body_case() != v1::Message::kUdpHandshake || m.udp_nonce().size() != kUdpNonceBytes)
    return std::nullopt;
  return std::move(*m.mutable_udp_nonce());
}

DatagramKind ParseDaemonDatagram(std::string_view datagram, std::string_view nonce,
                                 v1::Message* m) {
  if (nonce.size() != kUdpNonceBytes || datagram.size() > size_t{1} << 30)
    return DatagramKind::kRejected;
  if (!m->ParseFromArray(datagram.data(), static_cast<int>(datagram.size())) ||
      !NonceEquals(m->udp_nonce(), nonce))
    return DatagramKind::kRejected;
  if (m->body_case() == v1::Message::kUdpHandshake) return DatagramKind::kHandshakeAck;
  if (m->body_case() == v1::Message::kPoseFrame && m->pose_frame().stream_seq() != 0)
    return DatagramKind::kPoseFrame;
  return DatagramKind::kRejected;
}

StreamSeqTracker::Verdict StreamSeqTracker::Take(uint64_t seq) {
  if (last_ == 0) {  // the first frame: nothing to compare with
    if (seq - 1 <= kResyncWindow) lost_ += seq - 1;
    last_ = seq;
    return kTaken;
  }
  if (seq > last_ && seq - last_ <= kResyncWindow) {
    lost_ += seq - last_ - 1;
    last_ = seq;
    run_ = 0;
    return kTaken;
  }
  if (seq <= last_ && last_ - seq <= kResyncWindow) {
    ++stale_;
    return kStale;
  }
  // Far from the sequence: start or continue a run of such frames.
  if (run_ > 0 && seq > run_last_ && seq - run_last_ <= kResyncWindow)
    ++run_;
  else
    run_ = 1;
  run_last_ = seq;
  if (run_ < kResyncFrames) {
    ++held_;
    return kHeld;
  }
  ++resyncs_;
  last_ = seq;
  run_ = 0;
  return kTaken;
}

}  // namespace cvbar
