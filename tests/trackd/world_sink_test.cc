// WorldSink: the world model's real nodes follow the tracked objects that
// drive them, their virtual children with them; objects missing from a
// frame, or unknown to the world, change nothing.
#include "server/trackd/world_sink.h"

#include <gtest/gtest.h>

#include "tests/trackd/sink_frames.h"
#include "tests/trackd/world_node.h"

namespace cvbar {
namespace {

using trackdtest::Node;

using testing_util::SinkFrames;

const WorldNode* Find(const WorldSnapshot& s, const std::string& name) {
  for (const WorldNode& n : s.nodes)
    if (n.name == name) return &n;
  return nullptr;
}

void ExpectPose(const Rigid3d& got, const Rigid3d& want, const std::string& what) {
  EXPECT_LT((got.translation - want.translation).norm(), 1e-12) << what;
  EXPECT_LT(got.rotation.angularDistance(want.rotation), 1e-12) << what;
}

class WorldSinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(world_.AddNode(Node("viewer", "real", "", "head")).ok());
    WorldNode probe = Node("probe", "virtual", "viewer");
    probe.mesh = "probe.obj";
    probe.parent_from_node = Rigid3d::Translation({0, 0, -0.1});
    ASSERT_TRUE(world_.AddNode(probe).ok());
    ASSERT_TRUE(world_.AddNode(Node("mount", "real")).ok());  // bound to nothing
  }
  WorldModel world_;
};

TEST_F(WorldSinkTest, RealNodesFollowTheirObjectsAndChildrenFollowThem) {
  WorldSink sink(&world_);
  const uint64_t version = world_.version();
  for (uint64_t seq = 0; seq < 3; ++seq) {
    const SinkFrames f(seq);
    ASSERT_TRUE(sink.Push(f.output()).ok());
    const WorldSnapshot s = world_.Snapshot();
    const Rigid3d head = f.poses.Find("head")->world_from_object;
    ExpectPose(Find(s, "viewer")->world_from_node, head, "viewer");
    ExpectPose(Find(s, "probe")->world_from_node, head * Rigid3d::Translation({0, 0, -0.1}),
               "probe");
    ExpectPose(Find(s, "mount")->world_from_node, Rigid3d(), "mount");
  }
  EXPECT_EQ(world_.version(), version);  // poses are not structure
  EXPECT_TRUE(sink.Stop().ok());
}

TEST_F(WorldSinkTest, MissingAndUnknownObjectsChangeNothing) {
  WorldSink sink(&world_);
  const SinkFrames seen(4);
  ASSERT_TRUE(sink.Push(seen.output()).ok());
  // The head lost, a stranger and an empty frame: the sink goes on, the
  // viewer keeps the head's last pose.
  SinkFrames lost(5);
  lost.poses.objects = {lost.poses.objects[1]};
  lost.poses.objects[0].name = "stranger";
  ASSERT_TRUE(sink.Push(lost.output()).ok());
  SinkFrames empty(6);
  empty.poses.objects.clear();
  ASSERT_TRUE(sink.Push(empty.output()).ok());
  ExpectPose(Find(world_.Snapshot(), "viewer")->world_from_node,
             seen.poses.Find("head")->world_from_object, "viewer");
  EXPECT_EQ(world_.Snapshot().nodes.size(), 3u);
  EXPECT_TRUE(sink.Stop().ok());
}

}  // namespace
}  // namespace cvbar
