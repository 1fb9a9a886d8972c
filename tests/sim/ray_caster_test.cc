#include "server/sim/ray_caster.h"

#include <gtest/gtest.h>

#include "server/sim/room.h"
#include "server/sim/synthetic_rig.h"

namespace cvbar {
namespace {

bool SameBytes(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(Room, CacheSharesOneImagePerGeometry) {
  const Rig rig = MakeSyntheticCameras(SyntheticRigOptions{});
  const cv::Mat a = CachedRoom(rig.cameras[0], RoomOptions{});
  const cv::Mat again = CachedRoom(rig.cameras[0], RoomOptions{});
  EXPECT_EQ(a.data, again.data);
  EXPECT_TRUE(SameBytes(a, RenderRoom(rig.cameras[0], RoomOptions{})));
  // Another camera or another texture seed: another room.
  const cv::Mat right = CachedRoom(rig.cameras[1], RoomOptions{});
  EXPECT_NE(right.data, a.data);
  EXPECT_GT(cv::norm(a, right, cv::NORM_L1), 0);
  RoomOptions seeded;
  seeded.seed = 7;
  EXPECT_GT(cv::norm(a, CachedRoom(rig.cameras[0], seeded), cv::NORM_L1), 0);
  // Untextured: one flat colour.
  RoomOptions flat;
  flat.textured = false;
  flat.flat_bgr = {10, 20, 30};
  cv::Mat diff;
  cv::absdiff(RenderRoom(rig.cameras[0], flat), cv::Scalar(10, 20, 30), diff);
  EXPECT_EQ(cv::countNonZero(diff.reshape(1)), 0);
}

// A RayCaster with default options is the default rig's camera: the two sets
// of defaults must not drift apart.
TEST(RayCaster, DefaultsRenderWhatTheDefaultRigRenders) {
  const SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  const RayCaster camera(rig.rig().cameras[1], 1, rig.Background(1), RayCastOptions{});
  cv::Mat image;
  camera.Render(rig.scene(), rig.scene().PosesAt(1.7), 1.7, 102, &image);
  EXPECT_TRUE(SameBytes(image, rig.RenderCamera(1, 1.7, 102)));
  // A buffer of the right size and type is drawn into, not replaced.
  const uchar* buffer = image.data;
  camera.Render(rig.scene(), rig.scene().PosesAt(1.8), 1.8, 103, &image);
  EXPECT_EQ(image.data, buffer);
  EXPECT_TRUE(SameBytes(image, rig.RenderCamera(1, 1.8, 103)));
}

TEST(RayCaster, CardsFollowTheirMarkerInTheirCameraAndInterval) {
  const SyntheticRig rig(SyntheticRigOptions{}, OcclusionScene(1, 1.0, 2.0));
  const RayCaster left(rig.rig().cameras[0], 0, rig.Background(0), RayCastOptions{});
  const RayCaster right(rig.rig().cameras[1], 1, rig.Background(1), RayCastOptions{});
  const SyntheticScene& scene = rig.scene();
  EXPECT_TRUE(right.Cards(scene, scene.PosesAt(0.9), 0.9).empty());
  EXPECT_TRUE(right.Cards(scene, scene.PosesAt(2.0), 2.0).empty());  // [begin, end)
  EXPECT_TRUE(left.Cards(scene, scene.PosesAt(1.5), 1.5).empty());
  const std::vector<PlacedCard> cards = right.Cards(scene, scene.PosesAt(1.5), 1.5);
  ASSERT_EQ(cards.size(), 1u);
  const Eigen::Vector2d red = rig.Truth(1.5).FindMarker("head.red")->views[1].pixel;
  EXPECT_NEAR(0.5 * (cards[0].x0 + cards[0].x1), red.x(), 1e-9);
  EXPECT_NEAR(0.5 * (cards[0].y0 + cards[0].y1), red.y(), 1e-9);
  EXPECT_NEAR(cards[0].x1 - cards[0].x0, 40, 1e-9);
  EXPECT_NEAR(cards[0].y1 - cards[0].y0, 40, 1e-9);
}

TEST(RayCaster, LinesOfSightAreBlockedByBodiesAndOtherMarkers) {
  SyntheticScene scene = DefaultScene();
  // Behind the skull, on the line of sight through the head.
  scene.props[0].markers.push_back({"head.hidden", {40, 40, 215}, {0.0, 0.01, 0.25}, 0.015});
  // Behind the cameras, which look towards +z.
  SyntheticProp behind;
  behind.name = "behind";
  behind.world_from_prop = StaticTrajectory(Rigid3d::Translation({0, 0.25, -1.0}));
  behind.markers = {{"behind.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
  scene.props.push_back(behind);
  const SyntheticRig rig(SyntheticRigOptions{}, scene);
  const RayCaster camera(rig.rig().cameras[0], 0, rig.Background(0), RayCastOptions{});
  const std::vector<bool> clear = camera.ClearLinesOfSight(rig.scene(), rig.scene().PosesAt(0.5));
  // Flattened order: head.red, head.green, head.blue, head.hidden, wand.yellow, behind.red.
  ASSERT_EQ(clear.size(), 6u);
  EXPECT_TRUE(clear[0]);
  EXPECT_TRUE(clear[1]);
  EXPECT_FALSE(clear[3]) << "the skull hides it";
  EXPECT_TRUE(clear[4]);
  EXPECT_FALSE(clear[5]) << "behind the camera";

  // Two balls on one ray of camera 0: the nearer hides the farther from it.
  const Eigen::Vector3d c0 = rig.rig().cameras[0].CentreInWorld();
  const Eigen::Vector3d near(0, 0, 1.5), far = c0 + 1.4 * (near - c0);
  SyntheticScene pair = StaticMarkerScene(near);
  SyntheticProp second = pair.props[0];
  second.name = "far";
  second.world_from_prop = StaticTrajectory(Rigid3d::Translation(far));
  second.markers[0].name = "far.red";
  pair.props.push_back(second);
  const std::vector<bool> seen = camera.ClearLinesOfSight(pair, pair.PosesAt(0));
  ASSERT_EQ(seen.size(), 2u);
  EXPECT_TRUE(seen[0]);
  EXPECT_FALSE(seen[1]);
  const RayCaster other(rig.rig().cameras[1], 1, rig.Background(1), RayCastOptions{});
  EXPECT_TRUE(other.ClearLinesOfSight(pair, pair.PosesAt(0))[1]) << "camera 1 sees both";
}

}  // namespace
}  // namespace cvbar
