#include "server/trackd/world_model.h"

#include <gtest/gtest.h>

#include "tests/trackd/world_node.h"

namespace cvbar {
namespace {

using trackdtest::Node;

TEST(WorldModel, VirtualToolFollowsTrackedWand) {
  WorldModel world;
  ASSERT_TRUE(world.AddNode(Node("wand", "real", "", "wand")).ok());
  WorldNode tool = Node("probe", "virtual", "wand");
  tool.mesh = "probe.obj";
  tool.parent_from_node.translation = {0, 0, -0.1};
  ASSERT_TRUE(world.AddNode(tool).ok());

  PoseFrame frame;
  ObjectPose wand;
  wand.name = "wand";
  wand.world_from_object.translation = {0.2, 0.1, 1.0};
  // 90 degrees about y: the wand's -z points along world -x.
  wand.world_from_object.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
  frame.objects.push_back(wand);
  world.UpdateFromPoses(frame);

  WorldSnapshot snap = world.Snapshot();
  ASSERT_EQ(snap.nodes.size(), 2u);
  const WorldNode& probe = snap.nodes[1];
  EXPECT_EQ(probe.name, "probe");
  EXPECT_NEAR((probe.world_from_node.translation - Eigen::Vector3d(0.1, 0.1, 1.0)).norm(), 0.0,
              1e-12);
  EXPECT_NEAR(probe.world_from_node.rotation.angularDistance(wand.world_from_object.rotation), 0.0,
              1e-12);
}

TEST(WorldModel, RefusesRealBelowVirtual) {
  WorldModel world;
  ASSERT_TRUE(world.AddNode(Node("tool", "virtual")).ok());
  Status s = world.AddNode(Node("hand", "real", "tool", "hand"));
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("real object cannot be attached below virtual 'tool'"),
            std::string::npos)
      << s.message();
  // Also through Attach, and deeper than one level.
  ASSERT_TRUE(world.AddNode(Node("lamp", "virtual", "tool")).ok());
  ASSERT_TRUE(world.AddNode(Node("head", "real", "", "head")).ok());
  EXPECT_EQ(world.Attach("head", "lamp").code(), StatusCode::kInvalidArgument);
}

TEST(WorldModel, RefusesDuplicatesUnknownParentsAndCycles) {
  WorldModel world;
  ASSERT_TRUE(world.AddNode(Node("a", "virtual")).ok());
  EXPECT_FALSE(world.AddNode(Node("a", "virtual")).ok());
  EXPECT_FALSE(world.AddNode(Node("b", "virtual", "nope")).ok());
  EXPECT_FALSE(world.AddNode(Node("c", "ghost")).ok());
  ASSERT_TRUE(world.AddNode(Node("b", "virtual", "a")).ok());
  EXPECT_FALSE(world.Attach("a", "b").ok());
  EXPECT_EQ(world.version(), 2u);
}

TEST(WorldModel, AttachKeepsParentsBeforeChildren) {
  WorldModel world;
  ASSERT_TRUE(world.AddNode(Node("child", "virtual")).ok());
  WorldNode parent = Node("parent", "virtual");
  parent.parent_from_node.translation = {1, 0, 0};
  ASSERT_TRUE(world.AddNode(parent).ok());
  ASSERT_TRUE(world.Attach("child", "parent").ok());
  WorldSnapshot snap = world.Snapshot();
  ASSERT_EQ(snap.nodes[0].name, "parent");
  EXPECT_NEAR(snap.nodes[1].world_from_node.translation.x(), 1.0, 1e-12);
}

}  // namespace
}  // namespace cvbar
