// Board views from a video, a live camera's frame stream and a recording,
// on synthetic views with exact truth:
//   - a lossless (FFV1) video of chessboard views, each held for 3 frames,
//     with empty frames between: every pose is found once, duplicates and
//     empty frames skipped, corners on the truth;
//   - the live-camera selection logic (LiveViewSelector) on a synthetic
//     sequence of detections: a view is kept once the board is still, a
//     still board is not kept twice, a pose already kept is not kept again
//     (the V4L2 capture itself needs a camera and is not tested here);
//   - a .cvbrec of the stereo rig of stereo_calibration_test.cc (20 pairs,
//     each set written twice, a set without a board): `cvbar-calib stereo
//     --recording` recovers the 0.30 m baseline within 0.2 %;
//   - bad input: an unknown --camera, two inputs at once, a video that does
//     not open, an unknown ChArUco dictionary: one line each.
#include "calib/board_views.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "calib/stereo_calibration.h"
#include "server/sim/board.h"
#include "server/sim/synthetic_rig.h"
#include "server/sources/recording.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"
#include "tests/vision/test_camera.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;

constexpr double kSquare = 0.04;

using cvbar::testing_util::TempDir;

BoardSpec Board() {
  BoardSpec b;
  b.square_m = kSquare;
  return b;
}

using testing_util::TestCamera;

// A chessboard looks the same turned by 180 degrees, so the detector may
// start from either end: the truth is compared in both orders.
double RmsToTruth(const BoardObservation& v, const std::vector<Eigen::Vector2d>& truth) {
  double sum = 0, reversed = 0;
  const size_t n = v.corners.size();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d p(v.corners[k].x, v.corners[k].y);
    sum += (p - truth[k]).squaredNorm();
    reversed += (p - truth[n - 1 - k]).squaredNorm();
  }
  return std::sqrt(std::min(sum, reversed) / n);
}

TEST(BoardViews, AVideoGivesEachPoseOnceWithDuplicatesAndEmptyFramesSkipped) {
  TempDir d;
  const std::string path = d.path() + "/board.avi";
  const BoardRenderer r(TestCamera(), Board());
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(r.camera(), Board(), 6, 31);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  // FFV1 is lossless and in Debian's OpenCV (FFmpeg backend): frame k of
  // the file is exactly what was written.
  cv::VideoWriter writer(path, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 30, cv::Size(640, 480),
                         false);
  ASSERT_TRUE(writer.isOpened());
  std::vector<std::vector<Eigen::Vector2d>> truth;
  const cv::Mat empty(480, 640, CV_8UC1, cv::Scalar(128));
  int frame = 0;
  std::vector<int> first_frames;
  for (size_t v = 0; v < poses->size(); ++v) {
    const BoardView view = r.Render((*poses)[v], 40 + v);
    truth.push_back(view.corners);
    first_frames.push_back(frame);
    for (int k = 0; k < 3; ++k, ++frame) writer.write(view.image);  // held still: duplicates
    writer.write(empty);
    ++frame;
  }
  writer.release();
  cv::Size size;
  Result<std::vector<BoardObservation>> views = DetectBoardVideo(path, {}, Board(), &size);
  ASSERT_TRUE(views.ok()) << views.status().message();
  EXPECT_EQ(size, cv::Size(640, 480));
  ASSERT_EQ(views->size(), poses->size());
  for (size_t v = 0; v < views->size(); ++v) {
    EXPECT_EQ((*views)[v].name, path + "#frame " + std::to_string(first_frames[v]));
    EXPECT_LT(RmsToTruth((*views)[v], truth[v]), 0.1) << (*views)[v].name;
  }
  // --every 2: frames 0, 2, 4, ...; the first of each pose's frames that
  // falls on the step is kept.
  VideoViewOptions every;
  every.every = 2;
  views = DetectBoardVideo(path, every, Board(), &size);
  ASSERT_TRUE(views.ok()) << views.status().message();
  ASSERT_EQ(views->size(), poses->size());
  for (const BoardObservation& v : *views) {
    const int k = std::stoi(v.name.substr(v.name.rfind(' ') + 1));
    EXPECT_EQ(k % 2, 0) << v.name;
  }
  // Not a video: one line naming it.
  std::ofstream(d.path() + "/not.avi") << "not a video";
  for (const std::string& bad : {d.path() + "/missing.avi", d.path() + "/not.avi"}) {
    Result<std::vector<BoardObservation>> v = DetectBoardVideo(bad, {}, Board(), &size);
    EXPECT_FALSE(v.ok());
    EXPECT_EQ(v.status().message(), "--video " + bad + ": cannot open");
  }
}

// A detection: the truth of a pose plus a small offset (the board held
// "still" in a hand moves a little).
BoardObservation Detection(const BoardRenderer& r, const Rigid3d& pose, double wobble_px) {
  BoardObservation v;
  v.name = "frame";
  for (const Eigen::Vector2d& p : r.ProjectCorners(pose, nullptr))
    v.corners.emplace_back(p.x() + wobble_px, p.y() - wobble_px);
  return v;
}

TEST(BoardViews, TheLiveSelectionKeepsStillNewPosesOnly) {
  const BoardRenderer r(TestCamera(), Board());
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(r.camera(), Board(), 2, 5);
  ASSERT_TRUE(poses.ok());
  const Rigid3d a = (*poses)[0], b = (*poses)[1];
  LiveViewOptions o;
  o.views = 3;
  LiveViewSelector s(o);
  auto offer = [&](const BoardObservation& v) { return s.Offer(v, "/dev/video0"); };
  // Moving towards pose a: 2 cm per frame is far more than still.
  for (int k = 5; k > 0; --k) {
    Rigid3d moving = a;
    moving.translation.x() += 0.02 * k;
    EXPECT_FALSE(offer(Detection(r, moving, 0)));
  }
  // Still at a: kept on the third still frame (the fourth at the pose).
  EXPECT_FALSE(offer(Detection(r, a, 0)));
  EXPECT_FALSE(offer(Detection(r, a, 0.2)));
  EXPECT_FALSE(offer(Detection(r, a, 0.1)));
  EXPECT_TRUE(offer(Detection(r, a, 0.3)));
  EXPECT_EQ(s.kept().back().name, "/dev/video0#view 0");
  // Still longer: the same view, not kept again.
  for (int k = 0; k < 5; ++k) EXPECT_FALSE(offer(Detection(r, a, 0.1 * (k % 2))));
  // The board lost, then at b and still: a new view.
  EXPECT_FALSE(offer(BoardObservation{}));
  for (int k = 0; k < 3; ++k) EXPECT_FALSE(offer(Detection(r, b, 0)));
  EXPECT_TRUE(offer(Detection(r, b, 0)));
  EXPECT_EQ(s.kept().back().name, "/dev/video0#view 1");
  // Back at a, still: a pose already kept adds nothing.
  for (int k = 0; k < 8; ++k) EXPECT_FALSE(offer(Detection(r, a, 0)));
  // A jittering board (1.5 px frame to frame) is never still.
  for (int k = 0; k < 8; ++k) {
    Rigid3d c = b;
    c.translation.y() += 0.05;
    EXPECT_FALSE(offer(Detection(r, c, k % 2 ? 1.5 : 0)));
  }
  EXPECT_EQ(s.kept().size(), 2u);
  EXPECT_FALSE(s.done());
}

// The stereo pair of stereo_calibration_test.cc.
Rig TruthRig() {
  Rig rig = MakeSyntheticCameras(SyntheticRigOptions{});
  rig.cameras[0].distortion << -0.2, 0.05, 0.001, -0.001, 0;
  rig.cameras[1].distortion << -0.15, 0.03, -0.0008, 0.0005, 0;
  return rig;
}

class RecordingViewsTest : public testing::Test {
 protected:
  static constexpr int kPairs = 20;
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    path_ = new std::string(dir_->path() + "/run.cvbrec");
    const Rig rig = TruthRig();
    BoardRenderOptions o;
    o.colour = true;  // recordings hold BGR
    const BoardRenderer left(rig.cameras[0], Board(), o), right(rig.cameras[1], Board(), o);
    Result<std::vector<Rigid3d>> poses = VariedBoardPoses(rig.cameras[0], Board(), 600, 77);
    ASSERT_TRUE(poses.ok());
    const Rigid3d c2_from_c1 =
        rig.cameras[1].camera_from_world * rig.cameras[0].camera_from_world.Inverse();
    std::unique_ptr<RecordingWriter> writer;
    int pairs = 0;
    uint64_t seq = 0;
    for (const Rigid3d& c1_from_board : *poses) {
      if (pairs == kPairs) break;
      // Only views camera 2 sees whole, the margin in too (12 px in).
      std::vector<bool> in;
      bool fits = true;
      for (const Eigen::Vector2d& p : right.ProjectCorners(c2_from_c1 * c1_from_board, &in))
        fits = fits && p.x() > 12 && p.y() > 12 && p.x() < 627 && p.y() < 467;
      if (!fits) continue;
      const BoardView r = right.Render(c2_from_c1 * c1_from_board, 3000 + pairs);
      const BoardView l = left.Render(c1_from_board, 2000 + pairs);
      FrameSet set;
      set.frames.resize(2);
      set.frames[0].image = l.image;
      set.frames[1].image = r.image;
      if (!writer) {
        Result<std::unique_ptr<RecordingWriter>> w =
            RecordingWriter::Create(*path_, HeaderFor(set, {"left", "right"}));
        ASSERT_TRUE(w.ok()) << w.status().message();
        writer = std::move(*w);
        // A set with no board first: left out.
        FrameSet blank = set;
        blank.frames[0].image = cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128));
        blank.frames[1].image = blank.frames[0].image;
        blank.seq = seq++;
        ASSERT_TRUE(writer->Append(blank).ok());
      }
      for (int k = 0; k < 2; ++k) {  // each pose held for two sets: one is a duplicate
        set.seq = seq++;
        set.t_capture_ns = static_cast<int64_t>(set.seq) * 33'000'000;
        ASSERT_TRUE(writer->Append(set).ok());
      }
      ++pairs;
    }
    ASSERT_EQ(pairs, kPairs);
    ASSERT_TRUE(writer->Close().ok());
  }
  static void TearDownTestSuite() {
    delete path_;
    delete dir_;
  }
  static TempDir* dir_;
  static std::string* path_;
};
TempDir* RecordingViewsTest::dir_ = nullptr;
std::string* RecordingViewsTest::path_ = nullptr;

TEST_F(RecordingViewsTest, SetsHoldEveryCamerasViewWithDuplicatesSkipped) {
  Result<BoardViewSets> sets = LoadRecordingViewSets(*path_, {}, Board());
  ASSERT_TRUE(sets.ok()) << sets.status().message();
  EXPECT_EQ(sets->cameras, (std::vector<std::string>{"left", "right"}));
  ASSERT_EQ(sets->sizes.size(), 2u);
  EXPECT_EQ(sets->sizes[1], cv::Size(640, 480));
  ASSERT_EQ(sets->sets.size(), static_cast<size_t>(kPairs));
  // Set 0 is blank, then each pose twice: the kept ones are 1, 3, 5, ...
  EXPECT_EQ(sets->sets[0][0].name, *path_ + "#set 1/left");
  EXPECT_EQ(sets->sets[1][1].name, *path_ + "#set 3/right");
  for (const auto& s : sets->sets) {
    ASSERT_EQ(s.size(), 2u);
    EXPECT_EQ(s[0].corners.size(), 54u) << s[0].name;
    EXPECT_EQ(s[1].corners.size(), 54u) << s[1].name;
  }
  EXPECT_EQ(RecordingCameraNames(*path_).value(), sets->cameras);
  cv::Size size;
  Result<std::vector<BoardObservation>> left = DetectBoardRecording(*path_, "left", Board(), &size);
  ASSERT_TRUE(left.ok()) << left.status().message();
  EXPECT_EQ(left->size(), static_cast<size_t>(kPairs));
  // Bad input: a camera that is not there, two cameras for one.
  left = DetectBoardRecording(*path_, "middle", Board(), &size);
  EXPECT_EQ(left.status().message(), *path_ + ": no camera 'middle' (cameras: left, right)");
  left = DetectBoardRecording(*path_, "", Board(), &size);
  EXPECT_EQ(left.status().message(),
            "--recording " + *path_ + ": 2 cameras (left, right): pick one with --camera");
}

TEST_F(RecordingViewsTest, TheStereoCommandCalibratesFromTheRecording) {
  const std::string bin = testing_util::BinDir() + "/cvbar-calib";
  const std::string out = dir_->path() + "/stereo.yml";
  testing_util::CommandResult r =
      testing_util::RunCommand(bin + " stereo --recording " + *path_ +
                               " --cameras left,right --board 9x6 --square 0.04 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const size_t at = r.out.find("baseline ");
  ASSERT_NE(at, std::string::npos) << r.out;
  const double baseline = std::stod(r.out.substr(at + 9));
  std::printf("stereo --recording: %s", r.out.substr(at).c_str());
  EXPECT_NEAR(baseline, 0.30, 0.30 * 0.002) << r.out;
  EXPECT_NE(r.out.find("20 pairs, 640x480"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(out));
  // Bad input, one line each: an unknown camera (exit 1, no file), a
  // recording with both --left (exit 2).
  r = testing_util::RunCommand(bin + " stereo --recording " + *path_ +
                               " --cameras left,middle --out " + dir_->path() + "/s2.yml");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-calib: " + *path_ + ": no camera 'middle' (cameras: left, right)\n");
  EXPECT_FALSE(fs::exists(dir_->path() + "/s2.yml"));
  r = testing_util::RunCommand(bin + " stereo --recording " + *path_ + " --left 'l/*.png' --out " +
                               dir_->path() + "/s3.yml");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "cvbar-calib: give either --left and --right, or --recording (see --help)\n");
}

TEST_F(RecordingViewsTest, TheCameraCommandNamesBadInputInOneLine) {
  const std::string bin = testing_util::BinDir() + "/cvbar-calib";
  const std::string out = dir_->path() + "/camera.yml";
  testing_util::CommandResult r = testing_util::RunCommand(bin + " camera --recording " + *path_ +
                                                           " --camera middle --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-calib: " + *path_ + ": no camera 'middle' (cameras: left, right)\n");
  r = testing_util::RunCommand(bin + " camera --images 'v/*.png' --video v.avi --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out,
            "cvbar-calib: give exactly one of --images, --video, --device, --recording (2 given) "
            "(see --help)\n");
  r = testing_util::RunCommand(bin + " camera --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out,
            "cvbar-calib: give exactly one of --images, --video, --device, --recording (0 given) "
            "(see --help)\n");
  r = testing_util::RunCommand(bin + " camera --video " + dir_->path() + "/none.avi --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-calib: --video " + dir_->path() + "/none.avi: cannot open\n");
  r = testing_util::RunCommand(bin +
                               " camera --images 'v/*.png' --board charuco:7x5 --square 0.04 " +
                               "--marker 0.03 --dictionary 9X9_7 --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out.rfind("cvbar-calib: --dictionary: '9X9_7' is not one of 4X4_50, ", 0), 0u)
      << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1);
  r = testing_util::RunCommand(bin + " camera --images 'v/*.png' --camera left --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "cvbar-calib: --camera: only with --recording (see --help)\n");
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace cvbar
