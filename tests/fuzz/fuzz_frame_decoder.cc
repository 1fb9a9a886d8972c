// fuzz_frame_decoder: FrameDecoder and proto/convert on hostile bytes.
//
// Input layout: byte 0 holds, in bits 0-2, the number k of chunk-size bytes
// that follow (0: the stream is fed in one piece) and, in bit 3, the decoder's
// limit (64 bytes or 4 KiB, so oversize lengths are cheap to reach). The k
// bytes give the sizes (1..256) of the pieces the rest, the stream, is fed
// in, cycling. After every Feed() every complete Message is pulled.
//
// Invariants checked against an independent reading of the stream:
//   - a frame is accepted only when its varint length is <= the limit and
//     exactly header + length bytes were consumed;
//   - a length over the limit is refused (RESOURCE_EXHAUSTED) as soon as the
//     varint is complete, before its payload arrived; errors are sticky;
//   - "need more" only when the varint or the payload is really incomplete;
//   - each Message re-encodes (EncodeFrame) and decodes back to equal bytes;
//   - each body converts with FromProto: quaternions unit, counts kept, an
//     Error never OK, a Teach request round-trips exactly.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/log.h"
#include "tests/fuzz/fuzz_util.h"

namespace cvbar::fuzz {
namespace {

struct Varint {
  uint64_t value = 0;
  size_t bytes = 0;
  bool complete = false;
  bool bad = false;  // longer than 10 bytes or above 2^64
};

// The frame header at the start of `s`, read the slow, obvious way.
Varint ReadVarint(std::string_view s) {
  Varint v;
  for (size_t i = 0; i < s.size(); ++i) {
    const uint8_t b = static_cast<uint8_t>(s[i]);
    if (i == 9 && b > 1) {  // bit 63 is the last one a uint64 has
      v.bad = true;
      return v;
    }
    v.value |= static_cast<uint64_t>(b & 0x7f) << (7 * i);
    v.bytes = i + 1;
    if (!(b & 0x80)) {
      v.complete = true;
      return v;
    }
  }
  return v;
}

void CheckUnit(const Eigen::Quaterniond& q, const char* what) {
  const double n = q.norm();
  FUZZ_ASSERT(std::isfinite(n) && std::abs(n - 1.0) < 1e-9, "%s: |q| = %g", what, n);
}

void CheckPose(const v1::ObjectPose& wire, const ObjectPose& p) {
  FUZZ_ASSERT(p.name == wire.name(), "ObjectPose name changed");
  FUZZ_ASSERT(p.dof == wire.dof(), "ObjectPose dof changed");
  CheckUnit(p.world_from_object.rotation, "ObjectPose.world_from_object");
  CheckUnit(p.raw_world_from_object.rotation, "ObjectPose.raw_world_from_object");
}

void CheckWorld(const v1::WorldSnapshot& wire) {
  const WorldSnapshot w = FromProto(wire);
  FUZZ_ASSERT(w.version == wire.version(), "WorldSnapshot version changed");
  FUZZ_ASSERT(w.nodes.size() == static_cast<size_t>(wire.nodes_size()), "node count changed");
  for (const WorldNode& n : w.nodes) {
    CheckUnit(n.parent_from_node.rotation, "WorldNode.parent_from_node");
    CheckUnit(n.world_from_node.rotation, "WorldNode.world_from_node");
  }
}

void CheckError(const v1::Error& e) {
  const Status s = FromProto(e);
  FUZZ_ASSERT(!s.ok(), "an Error message converted to OK");
  FUZZ_ASSERT(!s.message().empty(), "an Error converted to a Status without a message");
}

// Converts the body to the plain structs and back, checking what must hold.
void CheckConvert(const v1::Message& m) {
  switch (m.body_case()) {
    case v1::Message::kHello: {
      const ServerInfo info = FromProto(m.hello());
      v1::Hello back;
      ToProto(info, &back);
      FUZZ_ASSERT(back.server_name() == m.hello().server_name(), "Hello name changed");
      FUZZ_ASSERT(back.capabilities_size() == m.hello().capabilities_size(),
                  "Hello capabilities changed");
      FUZZ_ASSERT(back.server_time_ns() == m.hello().server_time_ns() &&
                      back.auth_required() == m.hello().auth_required() &&
                      back.udp_available() == m.hello().udp_available(),
                  "Hello clock, auth or UDP fields changed");
      break;
    }
    case v1::Message::kDescriptions:
      for (const v1::ObjectDescription& d : m.descriptions().objects()) {
        const ObjectInfo info = FromProto(d);
        v1::ObjectDescription back;
        ToProto(info, d.id(), &back);
        FUZZ_ASSERT(back.id() == d.id() && back.name() == d.name(),
                    "ObjectDescription id or name changed");
      }
      break;
    case v1::Message::kPoseFrame: {
      const v1::PoseFrame& wire = m.pose_frame();
      const PoseFrame f = FromProto(wire);
      FUZZ_ASSERT(
          f.seq == wire.seq() && f.objects.size() == static_cast<size_t>(wire.objects_size()),
          "PoseFrame seq or object count changed");
      for (int i = 0; i < wire.objects_size(); ++i) CheckPose(wire.objects(i), f.objects[i]);
      v1::PoseFrame again;
      ToProto(f, &again);
      const PoseFrame g = FromProto(again);
      for (size_t i = 0; i < f.objects.size(); ++i)
        FUZZ_ASSERT(g.objects[i].world_from_object.rotation.isApprox(
                        f.objects[i].world_from_object.rotation, 1e-12),
                    "a unit quaternion changed on a second round trip");
      break;
    }
    case v1::Message::kQuery:
      if (m.query().kind_case() == v1::Query::kTeach) {
        v1::Query::Teach back;
        ToProto(FromProto(m.query().teach()), &back);
        FUZZ_ASSERT(
            DeterministicBytes(back) == DeterministicBytes(m.query().teach()) ||
                !m.query().teach().GetReflection()->GetUnknownFields(m.query().teach()).empty(),
            "Teach request did not round-trip");
      }
      if (m.query().kind_case() == v1::Query::kSwapBarrier) {
        const v1::Query::SwapBarrier& sb = m.query().swap_barrier();
        v1::Query::SwapBarrier back;
        ToProto(FromProto(sb), &back);
        FUZZ_ASSERT(DeterministicBytes(back) == DeterministicBytes(sb) ||
                        !sb.GetReflection()->GetUnknownFields(sb).empty(),
                    "SwapBarrier request did not round-trip");
      }
      break;
    case v1::Message::kReply: {
      const v1::Reply& r = m.reply();
      switch (r.result_case()) {
        case v1::Reply::kPose:
          CheckPose(r.pose(), FromProto(r.pose()));
          break;
        case v1::Reply::kObjects:
          FUZZ_ASSERT(
              FromProto(r.objects()).size() == static_cast<size_t>(r.objects().objects_size()),
              "ObjectList count changed");
          break;
        case v1::Reply::kStats:
          FUZZ_ASSERT(FromProto(r.stats()).values.size() == r.stats().values().size(),
                      "Stats count changed");
          break;
        case v1::Reply::kWorld:
          CheckWorld(r.world());
          break;
        case v1::Reply::kTeach:
          FUZZ_ASSERT(FromProto(r.teach()).marker == r.teach().marker(), "TeachResult changed");
          break;
        case v1::Reply::kParameter: {
          v1::Parameter back;
          ToProto(FromProto(r.parameter()), &back);
          FUZZ_ASSERT(back.key() == r.parameter().key() && back.value() == r.parameter().value(),
                      "Parameter changed");
          break;
        }
        case v1::Reply::kParameters:
          FUZZ_ASSERT(FromProto(r.parameters()).size() ==
                          static_cast<size_t>(r.parameters().parameters_size()),
                      "ParameterList count changed");
          break;
        case v1::Reply::kSwapBarrier: {
          v1::SwapBarrierResult back;
          ToProto(FromProto(r.swap_barrier()), &back);
          FUZZ_ASSERT(
              DeterministicBytes(back) == DeterministicBytes(r.swap_barrier()) ||
                  !r.swap_barrier().GetReflection()->GetUnknownFields(r.swap_barrier()).empty(),
              "SwapBarrierResult did not round-trip");
          break;
        }
        case v1::Reply::kError:
          CheckError(r.error());
          break;
        default:
          break;
      }
      break;
    }
    case v1::Message::kWorld:
      CheckWorld(m.world());
      break;
    case v1::Message::kError:
      CheckError(m.error());
      break;
    default:
      break;
  }
}

// EncodeFrame, then a fresh decoder, must give the same message back.
void CheckReencode(const v1::Message& m) {
  Result<std::string> frame = EncodeFrame(m);
  FUZZ_ASSERT(frame.ok(), "re-encoding a decoded message failed: %s",
              frame.status().ToString().c_str());
  FrameDecoder dec;
  dec.Feed(*frame);
  v1::Message back;
  Result<bool> got = dec.Next(&back);
  FUZZ_ASSERT(got.ok() && *got, "a re-encoded frame did not decode");
  FUZZ_ASSERT(dec.buffered_bytes() == 0, "a re-encoded frame left %zu bytes", dec.buffered_bytes());
  FUZZ_ASSERT(DeterministicBytes(back) == DeterministicBytes(m), "re-encode did not round-trip");
}

}  // namespace
}  // namespace cvbar::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  cvbar::SetLogSpec("error");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cvbar;
  using namespace cvbar::fuzz;
  if (size == 0) return 0;
  const size_t k = data[0] & 0x7;
  const size_t max = (data[0] & 0x8) ? 64 : 4096;
  if (size < 1 + k) return 0;
  const uint8_t* sizes = data + 1;
  const std::string_view stream(reinterpret_cast<const char*>(data + 1 + k), size - 1 - k);

  FrameDecoder dec(FrameDecoder::Options{max});
  size_t fed = 0, consumed = 0, chunk = 0;
  v1::Message msg;
  while (fed < stream.size()) {
    const size_t n =
        k == 0 ? stream.size() : std::min<size_t>(1 + sizes[chunk++ % k], stream.size() - fed);
    dec.Feed(stream.substr(fed, n));
    fed += n;
    FUZZ_ASSERT(dec.buffered_bytes() == fed - consumed, "buffered %zu, expected %zu",
                dec.buffered_bytes(), fed - consumed);
    for (;;) {
      const std::string_view rest = stream.substr(consumed, fed - consumed);
      const Varint v = ReadVarint(rest);
      const size_t before = dec.buffered_bytes();
      Result<bool> got = dec.Next(&msg);
      if (!got.ok()) {
        const StatusCode c = got.status().code();
        FUZZ_ASSERT(c == StatusCode::kInvalidArgument || c == StatusCode::kResourceExhausted,
                    "unexpected error %s", got.status().ToString().c_str());
        if (c == StatusCode::kResourceExhausted)
          FUZZ_ASSERT(v.complete && v.value > max, "RESOURCE_EXHAUSTED for length %llu <= %zu",
                      static_cast<unsigned long long>(v.value), max);
        if (v.bad)
          FUZZ_ASSERT(c == StatusCode::kInvalidArgument, "bad varint not INVALID_ARGUMENT");
        // Sticky: the same error again, and more bytes are ignored.
        Result<bool> again = dec.Next(&msg);
        FUZZ_ASSERT(!again.ok() && again.status().code() == c, "error not sticky");
        dec.Feed("x");
        FUZZ_ASSERT(dec.buffered_bytes() == before, "Feed() after an error buffered bytes");
        return 0;
      }
      FUZZ_ASSERT(!v.bad, "a varint longer than 10 bytes or above 2^64 was accepted");
      if (!*got) {
        FUZZ_ASSERT(!v.complete || (v.value <= max && v.bytes + v.value > rest.size()),
                    "need-more with a complete frame (or an oversize length) buffered");
        break;
      }
      FUZZ_ASSERT(v.complete && v.value <= max, "accepted a frame of %llu bytes over the %zu limit",
                  static_cast<unsigned long long>(v.value), max);
      const size_t used = before - dec.buffered_bytes();
      FUZZ_ASSERT(used == v.bytes + v.value, "consumed %zu bytes for a %zu + %llu byte frame", used,
                  v.bytes, static_cast<unsigned long long>(v.value));
      consumed += used;
      CheckConvert(msg);
      CheckReencode(msg);
    }
  }
  return 0;
}
