// PublishSink: every PoseFrame reaches the pose server's subscribers, and
// the world snapshot goes out at start and whenever the world's structure
// changes (not on pose updates); with nobody subscribed, or the server
// stopped under it, Push goes on without blocking or failing.
#include "server/trackd/publish_sink.h"

#include <gtest/gtest.h>

#include "tests/net/stream_fixture.h"
#include "tests/trackd/sink_frames.h"
#include "tests/trackd/world_node.h"

namespace cvbar {
namespace {

using trackdtest::Node;

using nettest::WaitUntil;
using testing_util::SinkFrames;

class PublishSinkTest : public nettest::StreamFixture {
 protected:
  void SetUp() override {
    ASSERT_TRUE(world_.AddNode(Node("viewer", "real", "", "head")).ok());
    StartServer();
  }
  // The newest world snapshot the client holds has `nodes` nodes.
  static bool WorldHas(PoseClient& c, size_t nodes) {
    return WaitUntil([&] {
      (void)c.GetStats();  // any call reads what arrived
      return c.latest_world() && c.latest_world()->nodes.size() == nodes;
    });
  }
  WorldModel world_;
};

TEST_F(PublishSinkTest, FramesReachSubscribersAndTheWorldFollowsItsStructure) {
  PublishSink sink(server_.get(), &world_);  // publishes the world once
  auto client = Subscribed(Opts());
  ASSERT_TRUE(client->latest_world().has_value());  // kept for late subscribers
  EXPECT_EQ(client->latest_world()->nodes.size(), 1u);
  EXPECT_EQ(client->latest_world()->version, world_.version());

  for (uint64_t seq = 1; seq <= 3; ++seq) ASSERT_TRUE(sink.Push(SinkFrames(seq).output()).ok());
  PoseFrame got;
  ASSERT_TRUE(ReadUntilSeq(*client, 3, &got));
  const PoseFrame want = SinkFrames(3).poses;
  EXPECT_EQ(got.t_capture_ns, want.t_capture_ns);
  ASSERT_EQ(got.objects.size(), 2u);
  EXPECT_EQ(got.objects[0].name, "head");
  EXPECT_TRUE(got.objects[0].tracked);
  EXPECT_NEAR(got.objects[0].world_from_object.translation.x(), 0.003, 1e-6);
  EXPECT_FALSE(got.objects[1].tracked);

  // A new node: the next Push sends the new snapshot.
  ASSERT_TRUE(world_.AddNode(Node("probe", "virtual", "viewer")).ok());
  ASSERT_TRUE(sink.Push(SinkFrames(4).output()).ok());
  ASSERT_TRUE(WorldHas(*client, 2));
  EXPECT_EQ(client->latest_world()->version, world_.version());
  EXPECT_TRUE(sink.Stop().ok());
}

TEST_F(PublishSinkTest, NobodySubscribedOrTheServerGoneIsNoError) {
  PublishSink sink(server_.get(), &world_);
  for (uint64_t seq = 0; seq < 100; ++seq) ASSERT_TRUE(sink.Push(SinkFrames(seq).output()).ok());
  // The server stops under the sink (the network is not the tracker's
  // business): Push still returns OK and publishes nothing.
  server_->Stop();
  ASSERT_TRUE(world_.AddNode(Node("mount", "real")).ok());
  for (uint64_t seq = 100; seq < 110; ++seq) ASSERT_TRUE(sink.Push(SinkFrames(seq).output()).ok());
  EXPECT_TRUE(sink.Stop().ok());
}

}  // namespace
}  // namespace cvbar
