#include "proto/framing.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <random>
#include <vector>

namespace cvbar {
namespace {

using google::protobuf::util::MessageDifferencer;

std::mt19937 Rng() { return std::mt19937(static_cast<unsigned>(std::rand())); }

v1::ObjectPose SamplePose(const std::string& name, double k) {
  v1::ObjectPose p;
  p.set_name(name);
  p.mutable_position_in_world()->set_x(0.1 * k);
  p.mutable_position_in_world()->set_y(-0.2 * k);
  p.mutable_position_in_world()->set_z(0.75 + k);
  p.mutable_world_from_object()->set_w(std::sqrt(0.5));
  p.mutable_world_from_object()->set_z(std::sqrt(0.5));
  p.mutable_velocity_in_world()->set_x(0.01 * k);
  p.mutable_raw_position_in_world()->set_z(0.7501 + k);
  p.set_tracked(k < 3);
  p.set_stale_age_s(k < 3 ? 0.0 : 0.25);
  p.set_dof(k < 1 ? 6 : 3);
  return p;
}

// One message of every kind the protocol has.
std::vector<v1::Message> EveryKind() {
  std::vector<v1::Message> all;
  v1::Message m;

  auto* hello = m.mutable_hello();
  hello->set_protocol_version(1);
  hello->set_server_name("cvbar-trackd test");
  hello->add_capabilities("pose-stream");
  hello->add_capabilities("teach");
  hello->set_canvas_width_m(2.4);
  hello->set_canvas_height_m(1.8);
  all.push_back(m);

  m.Clear();
  m.mutable_subscribe()->set_client_name("cvbar-render");
  all.push_back(m);

  m.Clear();
  auto* f = m.mutable_pose_frame();
  f->set_seq(1234567890123ull);
  f->set_t_capture_ns(987654321012345678ll);
  f->set_t_publish_ns(987654321015345678ll);
  for (int i = 0; i < 8; ++i) *f->add_objects() = SamplePose("obj" + std::to_string(i), i);
  all.push_back(m);

  m.Clear();
  m.mutable_query()->set_request_id(1);
  m.mutable_query()->mutable_get_pose()->set_name("head");
  all.push_back(m);
  m.mutable_query()->set_request_id(2);
  m.mutable_query()->mutable_get_pose()->set_at_ns(-5);  // presence matters: optional field
  all.push_back(m);
  m.Clear();
  m.mutable_query()->set_request_id(3);
  m.mutable_query()->mutable_list_objects();
  all.push_back(m);
  m.mutable_query()->set_request_id(4);
  m.mutable_query()->mutable_get_stats();
  all.push_back(m);
  m.mutable_query()->set_request_id(5);
  m.mutable_query()->mutable_get_world();
  all.push_back(m);
  m.mutable_query()->set_request_id(6);
  auto* t = m.mutable_query()->mutable_teach();
  t->set_camera(1);
  t->set_x(10);
  t->set_y(20);
  t->set_w(30);
  t->set_h(40);
  t->set_marker("red");
  all.push_back(m);

  m.Clear();
  m.mutable_reply()->set_request_id(1);
  *m.mutable_reply()->mutable_pose() = SamplePose("head", 0.5);
  all.push_back(m);
  m.mutable_reply()->set_request_id(3);
  auto* o = m.mutable_reply()->mutable_objects()->add_objects();
  o->set_name("head");
  o->set_kind("head");
  o->set_dof(6);
  all.push_back(m);
  m.mutable_reply()->set_request_id(4);
  (*m.mutable_reply()->mutable_stats()->mutable_values())["tracker.rate_hz"] = 59.94;
  (*m.mutable_reply()->mutable_stats()->mutable_values())["net.clients"] = 3;
  all.push_back(m);
  m.mutable_reply()->set_request_id(6);
  auto* tr = m.mutable_reply()->mutable_teach();
  tr->set_marker("red");
  tr->set_hue_min(170);
  tr->set_hue_max(8);
  tr->set_sat_min(90);
  tr->set_val_min(60);
  all.push_back(m);
  m.mutable_reply()->set_request_id(7);
  m.mutable_reply()->mutable_error()->set_code(v1::ERROR_CODE_NOT_FOUND);
  m.mutable_reply()->mutable_error()->set_message("no object named 'foo'");
  all.push_back(m);

  v1::WorldSnapshot w;
  w.set_version(42);
  auto* n = w.add_nodes();
  n->set_name("head_node");
  n->set_kind("real");
  n->set_tracked_object("head");
  n->mutable_position_in_world()->set_z(0.8);
  n = w.add_nodes();
  n->set_name("skull");
  n->set_kind("virtual");
  n->set_parent("head_node");
  n->set_mesh("ch2.nii.gz");
  n->mutable_parent_from_node()->set_w(1);
  m.Clear();
  *m.mutable_reply()->mutable_world() = w;
  m.mutable_reply()->set_request_id(5);
  all.push_back(m);
  m.Clear();
  *m.mutable_world() = w;
  all.push_back(m);

  m.Clear();
  m.mutable_error()->set_code(v1::ERROR_CODE_INVALID_ARGUMENT);
  m.mutable_error()->set_message("frame of 5 bytes is not a valid cvbar.v1.Message");
  all.push_back(m);
  return all;
}

std::string Encode(const v1::Message& m, size_t max = kDefaultMaxFrameBytes) {
  Result<std::string> r = EncodeFrame(m, max);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? *r : std::string();
}

TEST(Varint, MatchesProtobufEncoding) {
  std::mt19937 rng = Rng();
  std::vector<uint64_t> values = {0,          1,    127, 128, 300, 16383, 16384, (1ull << 32) - 1,
                                  1ull << 63, ~0ull};
  for (int i = 0; i < 200; ++i) values.push_back(static_cast<uint64_t>(rng()) << (rng() % 40));
  for (uint64_t v : values) {
    std::string ours;
    AppendVarint(v, &ours);
    uint8_t theirs[16];
    uint8_t* end = google::protobuf::io::CodedOutputStream::WriteVarint64ToArray(v, theirs);
    EXPECT_EQ(ours, std::string(reinterpret_cast<char*>(theirs), end - theirs)) << v;
    EXPECT_LE(ours.size(), static_cast<size_t>(kMaxVarintBytes));
  }
}

TEST(FrameDecoder, RoundTripsEveryMessageKindInOneStream) {
  const std::vector<v1::Message> all = EveryKind();
  std::string stream;
  for (const auto& m : all) ASSERT_TRUE(AppendFrame(m, &stream).ok());
  FrameDecoder dec;
  dec.Feed(stream);
  v1::Message got;
  for (const auto& want : all) {
    Result<bool> r = dec.Next(&got);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ASSERT_TRUE(*r);
    EXPECT_TRUE(MessageDifferencer::Equals(want, got))
        << "want " << want.ShortDebugString() << "\ngot  " << got.ShortDebugString();
  }
  Result<bool> r = dec.Next(&got);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(*r);
  EXPECT_EQ(dec.buffered_bytes(), 0u);
}

TEST(FrameDecoder, OptionalAtNsKeepsPresence) {
  v1::Message m;
  m.mutable_query()->mutable_get_pose()->set_name("head");
  FrameDecoder dec;
  dec.Feed(Encode(m));
  v1::Message got;
  ASSERT_TRUE(*dec.Next(&got));
  EXPECT_FALSE(got.query().get_pose().has_at_ns());
  m.mutable_query()->mutable_get_pose()->set_at_ns(0);
  dec.Feed(Encode(m));
  ASSERT_TRUE(*dec.Next(&got));
  EXPECT_TRUE(got.query().get_pose().has_at_ns());
  EXPECT_EQ(got.query().get_pose().at_ns(), 0);
}

TEST(FrameDecoder, TruncatedFrameCompletesWhenTheRestArrives) {
  const std::string frame = Encode(EveryKind()[2]);  // the PoseFrame, > 128 bytes: 2-byte length
  ASSERT_GT(frame.size(), 130u);
  FrameDecoder dec;
  v1::Message got;
  dec.Feed(frame.substr(0, frame.size() - 1));
  Result<bool> r = dec.Next(&got);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(*r);
  dec.Feed(frame.substr(frame.size() - 1));
  r = dec.Next(&got);
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(*r);
  EXPECT_EQ(got.pose_frame().objects_size(), 8);
}

TEST(FrameDecoder, ByteByByte) {
  const std::vector<v1::Message> all = EveryKind();
  std::string stream;
  for (const auto& m : all) ASSERT_TRUE(AppendFrame(m, &stream).ok());
  FrameDecoder dec;
  v1::Message got;
  size_t decoded = 0;
  for (char c : stream) {
    dec.Feed(&c, 1);
    Result<bool> r = dec.Next(&got);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    if (*r) {
      ASSERT_LT(decoded, all.size());
      EXPECT_TRUE(MessageDifferencer::Equals(all[decoded], got)) << decoded;
      ++decoded;
      Result<bool> again = dec.Next(&got);  // a frame ends at most once per byte
      ASSERT_TRUE(again.ok());
      EXPECT_FALSE(*again);
    }
  }
  EXPECT_EQ(decoded, all.size());
}

TEST(FrameDecoder, EmptyFrameIsAMessageWithoutBody) {
  FrameDecoder dec;
  dec.Feed(std::string(1, '\0'));
  v1::Message got;
  Result<bool> r = dec.Next(&got);
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(*r);
  EXPECT_EQ(got.body_case(), v1::Message::BODY_NOT_SET);
}

TEST(FrameDecoder, OversizeLengthRejectedBeforeThePayloadArrives) {
  FrameDecoder dec(FrameDecoder::Options{.max_frame_bytes = 1000});
  std::string header;
  AppendVarint(1001, &header);
  dec.Feed(header);  // no payload at all
  v1::Message got;
  Result<bool> r = dec.Next(&got);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(r.status().message().find("1001"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("1000"), std::string::npos) << r.status().message();

  // Default limit: 1 MiB + 1 declared, rejected with nothing buffered beyond the header.
  FrameDecoder big;
  header.clear();
  AppendVarint(kDefaultMaxFrameBytes + 1, &header);
  big.Feed(header);
  r = big.Next(&got);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kResourceExhausted);
  EXPECT_LE(big.buffered_bytes(), header.size());
}

TEST(FrameDecoder, FrameOfExactlyTheMaximumIsAccepted) {
  v1::Message m;
  m.mutable_error()->set_code(v1::ERROR_CODE_INTERNAL);
  m.mutable_error()->set_message(std::string(1000, 'x'));
  const size_t size = m.ByteSizeLong();
  FrameDecoder dec(FrameDecoder::Options{.max_frame_bytes = size});
  dec.Feed(Encode(m));
  v1::Message got;
  Result<bool> r = dec.Next(&got);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(*r);
  EXPECT_FALSE(EncodeFrame(m, size - 1).ok());
}

TEST(FrameDecoder, LengthVarintLongerThanTenBytes) {
  FrameDecoder dec;
  dec.Feed(std::string(11, '\x80'));
  v1::Message got;
  Result<bool> r = dec.Next(&got);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("longer than 10 bytes"), std::string::npos);
}

TEST(FrameDecoder, LengthVarintOverflowing64Bits) {
  FrameDecoder dec;
  std::string v(9, '\xff');
  v.push_back('\x02');  // bit 64
  dec.Feed(v);
  v1::Message got;
  Result<bool> r = dec.Next(&got);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("overflows"), std::string::npos);
}

TEST(FrameDecoder, UnparseablePayloadIsInvalidArgumentAndSticky) {
  FrameDecoder dec;
  dec.Feed(std::string("\x05\xff\xff\xff\xff\xff", 6));  // wire type 7 does not exist
  v1::Message got;
  Result<bool> r = dec.Next(&got);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("5 bytes"), std::string::npos);
  // The stream lost sync: a valid frame afterwards does not help.
  dec.Feed(Encode(EveryKind()[0]));
  r = dec.Next(&got);
  EXPECT_FALSE(r.ok());
  EXPECT_FALSE(dec.error().ok());
  dec.Reset();
  dec.Feed(Encode(EveryKind()[0]));
  r = dec.Next(&got);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(*r);
}

TEST(FrameEncoder, RefusesOversizeMessageAndLeavesOutputUnchanged) {
  v1::Message m;
  m.mutable_error()->set_message(std::string(2000, 'x'));
  std::string out = "prefix";
  Status s = AppendFrame(m, &out, 1024);
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted);
  EXPECT_NE(s.message().find("1024"), std::string::npos) << s.message();
  EXPECT_EQ(out, "prefix");
}

TEST(FrameDecoder, OptionsCheckNamesTheField) {
  Status s = FrameDecoder::Options{.max_frame_bytes = 0}.Check();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("max_frame_bytes"), std::string::npos);
  EXPECT_TRUE(FrameDecoder::Options{}.Check().ok());
}

// Random and mutated inputs in random chunks: the decoder must never crash,
// never buffer more than one frame plus one chunk, and whatever it accepts
// must be a message that encodes again.
TEST(FrameDecoder, RandomInputsNeverCrash) {
  std::mt19937 rng = Rng();
  const std::vector<v1::Message> all = EveryKind();
  std::string valid;
  for (const auto& m : all) ASSERT_TRUE(AppendFrame(m, &valid).ok());
  constexpr size_t kMax = 4096;
  size_t errors = 0, frames = 0;
  for (int iter = 0; iter < 3000; ++iter) {
    std::string input;
    switch (iter % 3) {
      case 0:  // pure noise
        input.resize(rng() % 512);
        for (char& c : input) c = static_cast<char>(rng());
        break;
      case 1: {  // valid stream with a few bytes flipped
        input = valid;
        const int flips = 1 + rng() % 4;
        for (int i = 0; i < flips; ++i)
          input[rng() % input.size()] ^= static_cast<char>(1 + rng() % 255);
        break;
      }
      case 2:  // valid stream cut at a random point, noise appended
        input = valid.substr(0, rng() % valid.size());
        for (int i = rng() % 64; i > 0; --i) input.push_back(static_cast<char>(rng()));
        break;
    }
    FrameDecoder dec(FrameDecoder::Options{.max_frame_bytes = kMax});
    v1::Message got;
    size_t pos = 0;
    bool failed = false;
    while (pos < input.size() && !failed) {
      const size_t chunk = std::min<size_t>(1 + rng() % 97, input.size() - pos);
      dec.Feed(input.data() + pos, chunk);
      pos += chunk;
      for (;;) {
        Result<bool> r = dec.Next(&got);
        if (!r.ok()) {
          EXPECT_TRUE(r.status().code() == StatusCode::kInvalidArgument ||
                      r.status().code() == StatusCode::kResourceExhausted)
              << r.status().ToString();
          failed = true;
          ++errors;
          break;
        }
        if (!*r) break;
        ++frames;
        EXPECT_TRUE(EncodeFrame(got, kMax).ok());
      }
      EXPECT_LE(dec.buffered_bytes(), kMax + kMaxVarintBytes + 97);
    }
  }
  // Both outcomes occur (the generator is not degenerate).
  EXPECT_GT(errors, 100u);
  EXPECT_GT(frames, 100u);
}

}  // namespace
}  // namespace cvbar
