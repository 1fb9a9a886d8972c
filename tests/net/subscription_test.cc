#include "server/net/subscription.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "proto/convert.h"
#include "proto/framing.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

using nettest::MakeFrame;

v1::PoseFrame ProtoFrame(uint64_t seq, int objects) {
  v1::PoseFrame f;
  ToProto(MakeFrame(seq, objects), &f);
  return f;
}

std::vector<std::string> Names(const v1::PoseFrame& f) {
  std::vector<std::string> v;
  for (const auto& o : f.objects()) v.push_back(o.name());
  return v;
}

TEST(Subscription, CheckNamesTheField) {
  SubscriptionOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.max_rate_hz = -1;
  EXPECT_NE(o.Check().message().find("subscribe.max_rate_hz"), std::string::npos);
  o.max_rate_hz = 1.0 / 0.0;
  EXPECT_NE(o.Check().message().find("subscribe.max_rate_hz"), std::string::npos);
  o = {};
  o.udp_port = 70000;
  EXPECT_NE(o.Check().message().find("subscribe.udp_port"), std::string::npos);
  o = {};
  o.objects = {"head", ""};
  EXPECT_NE(o.Check().message().find("subscribe.objects"), std::string::npos);
}

// Issue 16 item 1: a Subscribe listing 200,000 names (or very long ones) is
// refused, naming the limit, instead of costing every published frame.
TEST(Subscription, CheckBoundsTheFilterAndNamesTheLimit) {
  SubscriptionOptions o;
  o.objects.assign(kMaxSubscribeObjects, "");
  for (size_t i = 0; i < o.objects.size(); ++i)
    o.objects[i] = std::to_string(i) + std::string(kMaxObjectNameBytes, 'x').substr(4);
  o.client_name.assign(kMaxClientNameBytes, 'c');
  EXPECT_TRUE(o.Check().ok()) << o.Check().ToString();  // the largest allowed

  SubscriptionOptions many = o;
  many.objects.push_back("one-more");
  EXPECT_EQ(many.Check().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(many.Check().message(), "subscribe.objects: 257 names, at most 256");

  SubscriptionOptions long_name;
  long_name.objects = {"head", std::string(kMaxObjectNameBytes + 1, 'n')};
  EXPECT_EQ(long_name.Check().message(), "subscribe.objects: name 1 has 129 bytes, at most 128");

  SubscriptionOptions long_client;
  long_client.client_name.assign(kMaxClientNameBytes + 1, 'c');
  EXPECT_EQ(long_client.Check().message(), "subscribe.client_name: 129 bytes, at most 128");
}

TEST(Subscription, EncodingKeyIsTheFilterSetAndById) {
  SubscriptionOptions a, b, c, d;
  EXPECT_EQ(ObjectFilter(a).key(), "");
  EXPECT_EQ(ObjectFilter().key(), "");
  a.objects = {"head", "wand"};
  b.objects = {"wand", "head", "head"};
  EXPECT_EQ(ObjectFilter(a).key(), ObjectFilter(b).key());
  c = a;
  c.by_id = true;
  EXPECT_NE(ObjectFilter(a).key(), ObjectFilter(c).key());
  d.objects = {"headwand"};  // no collision by concatenation
  EXPECT_NE(ObjectFilter(a).key(), ObjectFilter(d).key());
  SubscriptionOptions rate = a;  // rate and UDP do not change the bytes
  rate.max_rate_hz = 10;
  rate.udp_port = 9999;
  EXPECT_EQ(ObjectFilter(rate).key(), ObjectFilter(a).key());
  EXPECT_TRUE(ObjectFilter(a).Wants("wand"));
  EXPECT_FALSE(ObjectFilter(a).Wants("headwand"));
  EXPECT_TRUE(ObjectFilter(c).by_id());
}

TEST(Subscription, ObjectIdsAreStableAndTheVersionCountsChanges) {
  ObjectIds ids;
  EXPECT_EQ(ids.version(), 0u);
  EXPECT_TRUE(ids.Register({"head", "wand"}));
  EXPECT_EQ(ids.version(), 1u);
  const uint32_t head = ids.Find("head");
  EXPECT_GE(head, 1u);
  EXPECT_NE(ids.Find("wand"), head);
  EXPECT_FALSE(ids.Register({"wand", "head"}));
  EXPECT_EQ(ids.version(), 1u);
  EXPECT_TRUE(ids.Register({"pen", "cup"}));  // two new names: one change
  EXPECT_EQ(ids.version(), 2u);
  EXPECT_EQ(ids.Find("head"), head);
  EXPECT_EQ(ids.Find("nobody"), 0u);
}

TEST(Subscription, RateGateAdmitsAtMostTheRate) {
  RateGate every;
  EXPECT_FALSE(every.limited());
  for (int i = 0; i < 5; ++i) EXPECT_TRUE(every.Admit(0));
  // 1 kHz offered for one second, 100 Hz asked: exactly 100 go.
  RateGate gate(100);
  int admitted = 0;
  int64_t last = -1;
  for (int64_t t = 0; t < 1'000'000'000; t += 1'000'000) {
    if (gate.Admit(t)) {
      ++admitted;
      if (last >= 0) {
        EXPECT_GE(t - last, 10'000'000);
      }
      last = t;
    } else {
      EXPECT_GT(gate.next_slot_ns(), t);
    }
  }
  EXPECT_EQ(admitted, 100);
}

TEST(Subscription, FilterKeepsTheAskedObjectsAndByIdReplacesNames) {
  const v1::PoseFrame frame = ProtoFrame(7, 4);  // obj0..obj3
  ObjectIds ids;
  ids.Register(Names(frame));
  SubscriptionOptions o;
  o.objects = {"obj3", "obj1", "absent"};
  v1::PoseFrame out;
  FilterFrame(frame, ObjectFilter(o), ids, &out);
  ASSERT_EQ(out.objects_size(), 2);
  EXPECT_EQ(out.objects(0).name(), "obj1");
  EXPECT_EQ(out.objects(1).name(), "obj3");
  EXPECT_EQ(out.seq(), 7u);
  EXPECT_EQ(out.t_capture_ns(), frame.t_capture_ns());

  o = {};
  o.by_id = true;
  FilterFrame(frame, ObjectFilter(o), ids, &out);
  ASSERT_EQ(out.objects_size(), 4);
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(out.objects(i).name().empty());
    EXPECT_EQ(out.objects(i).id(), ids.Find(frame.objects(i).name()));
    EXPECT_EQ(out.objects(i).position_in_world().x(), frame.objects(i).position_in_world().x());
  }
  EXPECT_LT(out.ByteSizeLong(), frame.ByteSizeLong());
}

TEST(Subscription, OneEncodingPerDistinctFilterAndById) {
  v1::Message all;
  *all.mutable_pose_frame() = ProtoFrame(3, 3);
  auto all_bytes = std::make_shared<const std::string>(all.SerializeAsString());
  FrameEncodings enc(all.pose_frame(), all_bytes, 1 << 20);
  ObjectIds ids;
  ids.Register(Names(all.pose_frame()));
  SubscriptionOptions plain_o, head1_o, head2_o, by_id_o;
  head1_o.objects = {"obj0"};
  head2_o.objects = {"obj0"};
  head2_o.max_rate_hz = 5;
  by_id_o.by_id = true;
  const ObjectFilter plain(plain_o), head1(head1_o), head2(head2_o), by_id(by_id_o);
  EXPECT_EQ(enc.For(plain, ids), all_bytes);  // the caller's encoding, no new one
  SharedBytes a = enc.For(head1, ids);
  EXPECT_EQ(enc.For(head2, ids), a);  // same bytes object
  SharedBytes b = enc.For(by_id, ids);
  EXPECT_NE(a, b);
  EXPECT_EQ(enc.encodings(), 2u);
  v1::Message m;
  ASSERT_TRUE(m.ParseFromString(*a));
  EXPECT_EQ(Names(m.pose_frame()), std::vector<std::string>{"obj0"});

  FrameEncodings tiny(all.pose_frame(), nullptr, 16);  // over max_bytes: null
  EXPECT_EQ(tiny.For(head1, ids), nullptr);
}

TEST(Subscription, StreamSeqTailSetsTheFieldWithoutTouchingTheRest) {
  v1::Message m;
  *m.mutable_pose_frame() = ProtoFrame(11, 3);
  const std::string payload = m.SerializeAsString();
  for (uint64_t seq : {uint64_t{1}, uint64_t{300}, ~uint64_t{0}}) {
    v1::Message back;
    ASSERT_TRUE(back.ParseFromString(payload + StreamSeqTail(seq)));
    ASSERT_TRUE(back.has_pose_frame());
    EXPECT_EQ(back.pose_frame().stream_seq(), seq);
    v1::PoseFrame without = back.pose_frame();
    without.clear_stream_seq();
    EXPECT_EQ(without.SerializeAsString(), m.pose_frame().SerializeAsString());
  }
  // As a TCP frame, through the real decoder.
  FrameDecoder decoder;
  const std::string framed = FrameWithTail(payload, StreamSeqTail(42));
  decoder.Feed(framed.data(), framed.size());
  v1::Message got;
  Result<bool> r = decoder.Next(&got);
  ASSERT_TRUE(r.ok() && *r);
  EXPECT_EQ(got.pose_frame().stream_seq(), 42u);
  EXPECT_EQ(got.pose_frame().seq(), 11u);
}

TEST(Subscription, DescriptionsListEveryIdWithWhatTheServiceKnows) {
  ObjectIds ids;
  ids.Register({"head", "wand"});
  ids.Register({"pen"});  // not listed by the service: name only
  ObjectInfo head{"head", "head", 6, {}};
  ObjectInfo wand{"wand", "rigid", 6, {Eigen::Vector3d(0.01, 0, 0), Eigen::Vector3d(0, 0.02, 0)}};
  v1::ObjectDescriptions d;
  BuildDescriptions(ids, {wand, head}, &d);
  EXPECT_EQ(d.version(), 2u);
  ASSERT_EQ(d.objects_size(), 3);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(d.objects(i).id(), ids.Find(d.objects(i).name()));
  EXPECT_LT(d.objects(0).id(), d.objects(1).id());  // ordered by id
  EXPECT_EQ(d.objects(0).name(), "head");
  EXPECT_EQ(d.objects(0).kind(), "head");
  EXPECT_EQ(d.objects(1).name(), "wand");
  ASSERT_EQ(d.objects(1).markers_in_object_size(), 2);
  EXPECT_DOUBLE_EQ(d.objects(1).markers_in_object(1).y(), 0.02);
  EXPECT_EQ(d.objects(2).name(), "pen");
  EXPECT_EQ(d.objects(2).kind(), "");
  const ObjectInfo back = FromProto(d.objects(1));
  EXPECT_EQ(back.kind, "rigid");
  ASSERT_EQ(back.markers_in_object.size(), 2u);
}

}  // namespace
}  // namespace cvbar
