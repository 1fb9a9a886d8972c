#include "server/vision/correspondence.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <random>
#include <set>

#include "server/vision/camera.h"

namespace cvbar {
namespace {

// Two cameras 0.3 m apart at 1.5 m, both looking at the canvas centre: the
// plane y = 0 is an epipolar plane and images to the row v = cy in both.
Rig StereoRig() {
  Rig rig;
  rig.cameras.push_back(LookAtCamera("left", 640, 480, 600.0, {-0.15, 0, 1.5}, {0, 0, 0}));
  rig.cameras.push_back(LookAtCamera("right", 640, 480, 600.0, {0.15, 0, 1.5}, {0, 0, 0}));
  return rig;
}

// StereoRig plus a camera above, which sees depth along the stereo pair's
// epipolar lines.
Rig TriRig() {
  Rig rig = StereoRig();
  rig.cameras.push_back(LookAtCamera("top", 640, 480, 600.0, {0.0, 0.8, 1.3}, {0, 0, 0}));
  return rig;
}

Eigen::Vector2d Px(const Rig& rig, int cam, const Eigen::Vector3d& X) {
  Eigen::Vector2d p;
  EXPECT_TRUE(rig.cameras[cam].Project(X, &p));
  return p;
}

CorrespondenceMatcher MakeMatcher(const Rig& rig, std::vector<int> expected,
                                  CorrespondenceOptions options = {}) {
  auto m = CorrespondenceMatcher::Create(rig, std::move(expected), options);
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  return std::move(m).value();
}

// The set of (camera, observation index) of each match, for comparing
// matchings independently of output order.
std::set<std::set<std::pair<int, int>>> Tracks(const std::vector<MatchedMarker>& matches) {
  std::set<std::set<std::pair<int, int>>> out;
  for (const auto& m : matches) {
    std::set<std::pair<int, int>> t;
    for (size_t v = 0; v < m.views.size(); ++v) t.emplace(m.views[v].first, m.observations[v]);
    out.insert(t);
  }
  return out;
}

TEST(Correspondence, SymmetricEpipolarDistanceIsZeroForTrueMatches) {
  const Rig rig = StereoRig();
  const Eigen::Matrix3d F = FundamentalMatrix(rig.cameras[0], rig.cameras[1]);
  const Eigen::Vector3d X(0.05, 0.1, -0.1);
  EXPECT_LT(SymmetricEpipolarDistance(F, Px(rig, 0, X), Px(rig, 1, X)), 1e-9);
  // Rows are (nearly) epipolar lines here: a vertical shift of 2 px in one
  // image is about 2 px from the line in both images.
  const double d =
      SymmetricEpipolarDistance(F, Px(rig, 0, X), Px(rig, 1, X) + Eigen::Vector2d(0, 2));
  EXPECT_NEAR(d, 2.0, 0.1);
}

TEST(Correspondence, GlobalAssignmentFixesWhatGreedyMatchingSwaps) {
  const Rig rig = StereoRig();
  const Eigen::Matrix3d F = FundamentalMatrix(rig.cameras[0], rig.cameras[1]);
  const Eigen::Vector3d X1(0, 0, 0);
  // X2, at another depth, is placed just above X1's epipolar plane so that
  // its exact images are 1.5 px off X1's epipolar lines.
  auto X2_at = [](double y) { return Eigen::Vector3d(0.08, y, -0.25); };
  double lo = 0, hi = 0.02;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    const double d = SymmetricEpipolarDistance(F, Px(rig, 0, X1), Px(rig, 1, X2_at(mid)));
    (d < 1.5 ? lo : hi) = mid;
  }
  const Eigen::Vector3d X2 = X2_at(lo);
  // Centroid errors of 1 px in the right image, both downwards: b2 moves
  // towards X1's line, b1 away from X2's.
  std::vector<BlobObservation> blobs = {{0, 0, Px(rig, 0, X1), 20},
                                        {0, 0, Px(rig, 0, X2), 20},
                                        {1, 0, Px(rig, 1, X1) + Eigen::Vector2d(0, 1.0), 20},
                                        {1, 0, Px(rig, 1, X2) + Eigen::Vector2d(0, 1.0), 20}};
  auto c = [&](int a, int b) {
    return SymmetricEpipolarDistance(F, blobs[a].pixel, blobs[b].pixel);
  };
  // The construction: the cheapest single pair is the wrong a1-b2, so both
  // nearest-line greedy (a1 first) and cheapest-edge-first greedy would end
  // with a1-b2 and a2-b1; the correct matching costs less in total.
  ASSERT_LT(c(0, 3), c(0, 2));
  ASSERT_LT(c(0, 3), c(1, 3));
  ASSERT_LT(c(1, 2), 3.0);  // the wrong leftover pair is within the gate
  ASSERT_LT(c(0, 2) + c(1, 3) + 0.5, c(0, 3) + c(1, 2));

  const auto matches = MakeMatcher(rig, {2}).Match(blobs);
  ASSERT_EQ(matches.size(), 2u);
  EXPECT_EQ(Tracks(matches),
            (std::set<std::set<std::pair<int, int>>>{{{0, 0}, {1, 2}}, {{0, 1}, {1, 3}}}));
  for (const auto& m : matches) {
    EXPECT_EQ(m.marker, 0);
    EXPECT_FALSE(m.ambiguous);
    EXPECT_LE(m.cost_px, 3.0);
  }
}

TEST(Correspondence, DistractorInOneCameraIsLeftUnmatched) {
  const Rig rig = StereoRig();
  const Eigen::Vector3d X1(-0.1, 0.05, 0.0), X2(0.1, -0.08, 0.1);
  // Colour 0 has two markers; the third colour-0 blob in the left image (a
  // reflection, say) has no partner near its epipolar line.
  std::vector<BlobObservation> blobs = {{0, 0, Px(rig, 0, X1), 20},
                                        {0, 0, Px(rig, 0, X2), 20},
                                        {0, 0, Px(rig, 0, X1) + Eigen::Vector2d(30, 25), 20},
                                        {1, 0, Px(rig, 1, X2), 20},
                                        {1, 0, Px(rig, 1, X1), 20}};
  for (std::vector<int> expected : {std::vector<int>{2}, std::vector<int>{}}) {
    const auto matches = MakeMatcher(rig, expected).Match(blobs);
    ASSERT_EQ(matches.size(), 2u);
    EXPECT_EQ(Tracks(matches),
              (std::set<std::set<std::pair<int, int>>>{{{0, 0}, {1, 4}}, {{0, 1}, {1, 3}}}));
    for (const auto& m : matches) EXPECT_FALSE(m.ambiguous);
  }
}

TEST(Correspondence, DistractorNearAnEpipolarLineIsFlagged) {
  const Rig rig = StereoRig();
  const Eigen::Vector3d X1(-0.1, 0.05, 0.0), X2(0.1, -0.08, 0.1);
  // A blob in the right image 0.2 px off X1's epipolar line: the image of a
  // point nearer the left camera on the same ray, nudged off the line.
  const Eigen::Vector3d on_ray =
      rig.cameras[0].CentreInWorld() + 0.8 * (X1 - rig.cameras[0].CentreInWorld());
  std::vector<BlobObservation> blobs = {{0, 0, Px(rig, 0, X1), 20},
                                        {0, 0, Px(rig, 0, X2), 20},
                                        {1, 0, Px(rig, 1, X1), 20},
                                        {1, 0, Px(rig, 1, X2), 20},
                                        {1, 0, Px(rig, 1, on_ray) + Eigen::Vector2d(0, 0.2), 20}};
  const Eigen::Matrix3d F = FundamentalMatrix(rig.cameras[0], rig.cameras[1]);
  ASSERT_NEAR(SymmetricEpipolarDistance(F, blobs[0].pixel, blobs[4].pixel), 0.2, 0.05);
  const auto matches = MakeMatcher(rig, {2}).Match(blobs);
  ASSERT_EQ(matches.size(), 2u);
  EXPECT_EQ(Tracks(matches),
            (std::set<std::set<std::pair<int, int>>>{{{0, 0}, {1, 2}}, {{0, 1}, {1, 3}}}));
  for (const auto& m : matches) EXPECT_EQ(m.ambiguous, m.observations[0] == 0);
}

TEST(Correspondence, ExpectedCountKeepsTheBestMatches) {
  const Rig rig = StereoRig();
  std::vector<Eigen::Vector3d> X = {{-0.1, 0.05, 0.0}, {0.1, -0.08, 0.1}, {0.0, 0.15, -0.1}};
  std::vector<BlobObservation> blobs;
  for (const auto& x : X) {
    blobs.push_back({0, 0, Px(rig, 0, x), 20});
    blobs.push_back({1, 0, Px(rig, 1, x), 20});
  }
  blobs[5].pixel.y() += 1.5;  // the third pair fits its epipolar line worst
  EXPECT_EQ(MakeMatcher(rig, {}).Match(blobs).size(), 3u);
  const auto matches = MakeMatcher(rig, {2}).Match(blobs);
  ASSERT_EQ(matches.size(), 2u);
  EXPECT_EQ(Tracks(matches),
            (std::set<std::set<std::pair<int, int>>>{{{0, 0}, {1, 1}}, {{0, 2}, {1, 3}}}));
}

TEST(Correspondence, DifferentColoursNeverMatch) {
  const Rig rig = StereoRig();
  const Eigen::Vector3d X(0.02, 0.03, 0.0);
  std::vector<BlobObservation> blobs = {{0, 0, Px(rig, 0, X), 20}, {1, 1, Px(rig, 1, X), 20}};
  EXPECT_TRUE(MakeMatcher(rig, {}).Match(blobs).empty());
  blobs.push_back({1, 0, Px(rig, 1, X), 20});
  blobs.push_back({0, -1, Px(rig, 0, X), 20});  // negative class: ignored
  const auto matches = MakeMatcher(rig, {}).Match(blobs);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].observations, (std::vector<int>{0, 2}));
}

TEST(Correspondence, ThreeCamerasBuildThreeViewTracks) {
  const Rig rig = TriRig();
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0.0, 0.1);
  std::uniform_real_distribution<double> u(-0.25, 0.25);
  for (int trial = 0; trial < 50; ++trial) {
    // Colour 0: 3 markers, colour 1: 2 markers; marker 4 hidden from the top camera.
    const std::vector<int> colour = {0, 0, 0, 1, 1};
    std::vector<Eigen::Vector3d> X;
    while (X.size() < 5) {
      const Eigen::Vector3d x(u(gen), u(gen), u(gen));
      // Same-coloured markers at least 5 cm apart (as on a real target).
      bool apart = true;
      for (size_t j = 0; j < X.size(); ++j)
        apart &= colour[j] != colour[X.size()] || (X[j] - x).norm() > 0.05;
      if (apart) X.push_back(x);
    }
    std::vector<BlobObservation> blobs;
    std::vector<int> truth;  // true marker of each blob
    for (int i = 0; i < 5; ++i) {
      for (int cam = 0; cam < 3; ++cam) {
        if (i == 4 && cam == 2) continue;
        blobs.push_back(
            {cam, colour[i], Px(rig, cam, X[i]) + Eigen::Vector2d(noise(gen), noise(gen)), 20});
        truth.push_back(i);
      }
    }
    std::vector<int> perm(blobs.size());
    std::iota(perm.begin(), perm.end(), 0);
    std::shuffle(perm.begin(), perm.end(), gen);
    std::vector<BlobObservation> shuffled;
    std::vector<int> shuffled_truth;
    for (int p : perm) {
      shuffled.push_back(blobs[p]);
      shuffled_truth.push_back(truth[p]);
    }
    const auto matches = MakeMatcher(rig, {3, 2}).Match(shuffled);
    ASSERT_EQ(matches.size(), 5u) << "trial " << trial;
    std::set<int> seen;
    for (const auto& m : matches) {
      const int who = shuffled_truth[m.observations[0]];
      for (int o : m.observations) EXPECT_EQ(shuffled_truth[o], who) << "trial " << trial;
      EXPECT_EQ(m.views.size(), who == 4 ? 2u : 3u) << "trial " << trial;
      EXPECT_EQ(m.marker, colour[who]);
      for (size_t v = 1; v < m.views.size(); ++v) EXPECT_LT(m.views[v - 1].first, m.views[v].first);
      seen.insert(who);
    }
    EXPECT_EQ(seen.size(), 5u);
  }
}

TEST(Correspondence, SameEpipolarPlaneIsDeterministicAndFlagged) {
  const Rig rig = StereoRig();
  // Both markers in the plane y = 0: every pairing has epipolar distance 0.
  const Eigen::Vector3d X1(-0.05, 0, 0.1), X2(0.1, 0, -0.2);
  std::vector<BlobObservation> blobs = {{0, 0, Px(rig, 0, X1), 20},
                                        {0, 0, Px(rig, 0, X2), 20},
                                        {1, 0, Px(rig, 1, X1), 20},
                                        {1, 0, Px(rig, 1, X2), 20}};
  const CorrespondenceMatcher matcher = MakeMatcher(rig, {2});
  const auto first = matcher.Match(blobs);
  ASSERT_EQ(first.size(), 2u);
  for (const auto& m : first) EXPECT_TRUE(m.ambiguous);
  // The same pixels in any order give the same pairing of pixels.
  auto pixel_pairs = [](const std::vector<MatchedMarker>& ms) {
    std::set<std::pair<std::pair<double, double>, std::pair<double, double>>> s;
    for (const auto& m : ms)
      s.insert({{m.views[0].second.x(), m.views[0].second.y()},
                {m.views[1].second.x(), m.views[1].second.y()}});
    return s;
  };
  std::vector<int> perm = {0, 1, 2, 3};
  while (std::next_permutation(perm.begin(), perm.end())) {
    std::vector<BlobObservation> p;
    for (int i : perm) p.push_back(blobs[i]);
    EXPECT_EQ(pixel_pairs(matcher.Match(p)), pixel_pairs(first));
  }

  // A third camera off the plane resolves it.
  const Rig tri = TriRig();
  blobs.push_back({2, 0, Px(tri, 2, X2), 20});
  blobs.push_back({2, 0, Px(tri, 2, X1), 20});
  const auto resolved = MakeMatcher(tri, {2}).Match(blobs);
  ASSERT_EQ(resolved.size(), 2u);
  EXPECT_EQ(Tracks(resolved), (std::set<std::set<std::pair<int, int>>>{{{0, 0}, {1, 2}, {2, 5}},
                                                                       {{0, 1}, {1, 3}, {2, 4}}}));
  for (const auto& m : resolved) EXPECT_FALSE(m.ambiguous);
}

TEST(Correspondence, CreateRejectsBadInput) {
  Rig one;
  one.cameras.push_back(StereoRig().cameras[0]);
  auto r = CorrespondenceMatcher::Create(one, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("cameras"), std::string::npos);
  r = CorrespondenceMatcher::Create(StereoRig(), {1, -1});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("correspondence.expected_per_marker[1]"), std::string::npos);
  CorrespondenceOptions o;
  o.max_epipolar_px = 0;
  r = CorrespondenceMatcher::Create(StereoRig(), {}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("correspondence.max_epipolar_px"), std::string::npos);
  o = {};
  o.max_reprojection_px = -1;
  EXPECT_NE(o.Check().message().find("correspondence.max_reprojection_px"), std::string::npos);
  o = {};
  o.ambiguity_margin_px = -1;
  EXPECT_NE(o.Check().message().find("correspondence.ambiguity_margin_px"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
