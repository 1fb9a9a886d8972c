#include "server/sources/file_sources.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "server/sim/synthetic_rig.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;

using cvbar::testing_util::TempDir;

// Renders n synthetic pairs into dir as left_%03d.png / right_%03d.png
// starting at index `first`; returns the images.
std::vector<std::vector<cv::Mat>> WritePairs(const TempDir& dir, int first, int n) {
  SyntheticRigOptions o;
  o.width = 320;
  o.height = 240;
  o.focal_px = 300;
  SyntheticRig rig(o, DefaultScene());
  std::vector<std::vector<cv::Mat>> all;
  for (int k = 0; k < n; ++k) {
    std::vector<cv::Mat> views = rig.Render(k / 30.0, static_cast<uint64_t>(k));
    char name[64];
    std::snprintf(name, sizeof(name), "left_%03d.png", first + k);
    EXPECT_TRUE(cv::imwrite(dir / name, views[0]));
    std::snprintf(name, sizeof(name), "right_%03d.png", first + k);
    EXPECT_TRUE(cv::imwrite(dir / name, views[1]));
    all.push_back(views);
  }
  return all;
}

TEST(FramePattern, AcceptsOneIntegerConversionOnly) {
  EXPECT_TRUE(CheckFramePattern("left_%04d.png").ok());
  EXPECT_TRUE(CheckFramePattern("/data/100%%/f%d.jpg").ok());
  EXPECT_TRUE(CheckFramePattern("%u").ok());
  EXPECT_FALSE(CheckFramePattern("left.png").ok());
  EXPECT_FALSE(CheckFramePattern("%d_%d.png").ok());
  EXPECT_FALSE(CheckFramePattern("%s.png").ok());
  EXPECT_FALSE(CheckFramePattern("%n%d").ok());
  EXPECT_FALSE(CheckFramePattern("f%ld.png").ok());
  EXPECT_FALSE(CheckFramePattern("f%").ok());
  EXPECT_EQ(FormatFramePath("left_%04d.png", 7), "left_0007.png");
  EXPECT_EQ(FormatFramePath("a%%b%d", 12), "a%b12");
}

TEST(TimestampTable, ParsesOneOrPerCameraTimesAndNamesBadLines) {
  TempDir dir;
  {
    std::ofstream f(dir / "ts.txt");
    f << "# index t_ns\n\n3 1000\n4 2000 2100\n";
  }
  Result<TimestampTable> t = TimestampTable::Load(dir / "ts.txt", 2);
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->size(), 2u);
  ASSERT_NE(t->Find(3), nullptr);
  EXPECT_EQ(*t->Find(3), (std::vector<int64_t>{1000, 1000}));
  EXPECT_EQ(*t->Find(4), (std::vector<int64_t>{2000, 2100}));
  EXPECT_EQ(t->Find(5), nullptr);
  {
    std::ofstream f(dir / "bad.txt");
    f << "0 10\n1 20 30 40\n";
  }
  const Result<TimestampTable> bad = TimestampTable::Load(dir / "bad.txt", 2);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(), dir / "bad.txt" + ":2: expected 1 or 2 times, got 3");
  {
    std::ofstream f(dir / "bad2.txt");
    f << "0 1.5e9\n";
  }
  EXPECT_NE(TimestampTable::Load(dir / "bad2.txt", 1).status().message().find(":1: not an integer"),
            std::string::npos);
  EXPECT_EQ(TimestampTable::Load(dir / "none.txt", 1).status().code(), StatusCode::kNotFound);
}

TEST(ImageSequenceSource, ReplaysTheFilesAndEndsCleanly) {
  TempDir dir;
  const auto written = WritePairs(dir, 5, 4);
  SourceConfig c;
  c.kind = "images";
  c.cameras = {{"left", dir / "left_%03d.png", "", ""}, {"right", dir / "right_%03d.png", "", ""}};
  c.start_index = 5;
  c.fps = 25;
  auto source = MakeFrameSource(c).value();
  ASSERT_TRUE(source->Start().ok());
  for (int k = 0; k < 4; ++k) {
    Result<FrameSet> set = source->Next();
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    EXPECT_EQ(set->seq, static_cast<uint64_t>(k));
    EXPECT_EQ(set->t_capture_ns, k * 40'000'000LL);
    for (int cam = 0; cam < 2; ++cam) {
      const CameraFrame& f = set->frames[static_cast<size_t>(cam)];
      EXPECT_EQ(f.seq, static_cast<uint64_t>(5 + k));
      EXPECT_EQ(f.origin, FormatFramePath(c.cameras[static_cast<size_t>(cam)].pattern, 5 + k));
      ASSERT_TRUE(f.ok());
      EXPECT_EQ(cv::norm(f.image, written[static_cast<size_t>(k)][static_cast<size_t>(cam)],
                         cv::NORM_INF),
                0);
    }
  }
  const Result<FrameSet> end = source->Next();
  EXPECT_EQ(end.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(end.status().message().find("index 9"), std::string::npos);
  const auto st = source->camera_status();
  EXPECT_EQ(st[0].name, "left");
  EXPECT_EQ(st[1].frames_delivered, 4u);
}

TEST(ImageSequenceSource, FileMissingForOneCameraIsDataLossNamingIt) {
  TempDir dir;
  WritePairs(dir, 0, 3);
  fs::remove(dir / "right_001.png");
  ImageSequenceSource::Options o;
  o.patterns = {dir / "left_%03d.png", dir / "right_%03d.png"};
  ImageSequenceSource source(o);
  ASSERT_TRUE(source.Start().ok());
  ASSERT_TRUE(source.Next().ok());
  const std::string expected =
      dir / "right_001.png" + ": missing while " + dir / "left_001.png" + " exists";
  for (int again = 0; again < 2; ++again) {  // not skipped: Next() repeats it
    const Result<FrameSet> gap = source.Next();
    EXPECT_EQ(gap.status().code(), StatusCode::kDataLoss);
    EXPECT_EQ(gap.status().message(), expected);
  }
  const auto st = source.camera_status();
  EXPECT_EQ(st[1].last_error, expected);
  EXPECT_EQ(st[0].frames_delivered, 1u);
  EXPECT_EQ(st[1].frames_delivered, 1u);
}

TEST(ImageSequenceSource, FileThatDoesNotDecodeIsDataLoss) {
  TempDir dir;
  WritePairs(dir, 0, 3);
  {
    std::ofstream f(dir / "left_002.png");
    f << "not a png";
  }
  ImageSequenceSource::Options o;
  o.patterns = {dir / "left_%03d.png", dir / "right_%03d.png"};
  ImageSequenceSource source(o);
  ASSERT_TRUE(source.Start().ok());
  ASSERT_TRUE(source.Next().ok());
  ASSERT_TRUE(source.Next().ok());
  const Result<FrameSet> bad = source.Next();
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(bad.status().message().rfind(dir / "left_002.png" + ": cannot decode image", 0), 0u)
      << bad.status().message();
  EXPECT_EQ(bad.status().message().find('\n'), std::string::npos) << "one line";
}

TEST(ImageSequenceSource, EndsWhereNoCameraHasAFile) {
  TempDir dir;
  WritePairs(dir, 0, 2);
  WritePairs(dir, 3, 1);  // index 2 missing for both: the end, 3 is never read
  ImageSequenceSource::Options o;
  o.patterns = {dir / "left_%03d.png", dir / "right_%03d.png"};
  ImageSequenceSource source(o);
  ASSERT_TRUE(source.Start().ok());
  ASSERT_TRUE(source.Next().ok());
  ASSERT_TRUE(source.Next().ok());
  const Result<FrameSet> end = source.Next();
  EXPECT_EQ(end.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(end.status().message().find("index 2"), std::string::npos);
}

TEST(ImageSequenceSource, TimestampsFileMissingAnIndexNamesFileAndIndex) {
  TempDir dir;
  WritePairs(dir, 0, 2);
  {
    std::ofstream f(dir / "ts.txt");
    f << "0 1000000\n";
  }
  ImageSequenceSource::Options o;
  o.patterns = {dir / "left_%03d.png", dir / "right_%03d.png"};
  o.timestamps_path = dir / "ts.txt";
  ImageSequenceSource source(o);
  ASSERT_TRUE(source.Start().ok());
  ASSERT_TRUE(source.Next().ok());
  const Result<FrameSet> bad = source.Next();
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(bad.status().message(),
            dir / "ts.txt" + ": no entry for index 1 (" + dir / "left_001.png" + ")");
}

TEST(ImageSequenceSource, TimestampsFileGivesTheTimes) {
  TempDir dir;
  WritePairs(dir, 0, 2);
  {
    std::ofstream f(dir / "ts.txt");
    f << "0 1000000 1000500\n1 17000000\n";
  }
  ImageSequenceSource::Options o;
  o.patterns = {dir / "left_%03d.png", dir / "right_%03d.png"};
  o.timestamps_path = dir / "ts.txt";
  ImageSequenceSource source(o);
  ASSERT_TRUE(source.Start().ok());
  const FrameSet s0 = source.Next().value();
  EXPECT_EQ(s0.frames[0].t_capture_ns, 1000000);
  EXPECT_EQ(s0.frames[1].t_capture_ns, 1000500);
  EXPECT_EQ(s0.t_capture_ns, 1000250);
  EXPECT_EQ(source.Next().value().t_capture_ns, 17000000);
}

TEST(ImageSequenceSource, ConfigErrorsNameTheField) {
  SourceConfig c;
  c.kind = "images";
  c.cameras = {{"", "a_%d.png", "", ""}, {"", "", "", ""}};
  EXPECT_EQ(c.Check().message(), "source.cameras[1].pattern: missing");
  c.cameras[1].pattern = "b_%d_%d.png";
  EXPECT_NE(c.Check().message().find("source.cameras[1].pattern: needs exactly one"),
            std::string::npos);
}

TEST(VideoFileSource, ReadsOneFilePerCamera) {
  TempDir dir;
  SyntheticRigOptions o;
  o.width = 320;
  o.height = 240;
  o.focal_px = 300;
  SyntheticRig rig(o, DefaultScene());
  std::vector<std::vector<cv::Mat>> frames;
  std::vector<cv::VideoWriter> writers(2);
  for (int c = 0; c < 2; ++c) {
    const std::string path = dir / ("cam" + std::to_string(c) + ".avi");
    writers[static_cast<size_t>(c)].open(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30,
                                         cv::Size(320, 240));
    if (!writers[static_cast<size_t>(c)].isOpened()) GTEST_FAIL() << "no MJPG video writer";
  }
  for (int k = 0; k < 6; ++k) {
    frames.push_back(rig.Render(k / 30.0, static_cast<uint64_t>(k)));
    for (int c = 0; c < 2; ++c)
      writers[static_cast<size_t>(c)].write(frames.back()[static_cast<size_t>(c)]);
  }
  for (auto& w : writers) w.release();
  // Camera 1's file is shorter: where it ends while the other goes on, the
  // set is DATA_LOSS naming it (not a silent run of empty frames).
  {
    cv::VideoWriter w(dir / "short.avi", cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30,
                      cv::Size(320, 240));
    for (int k = 0; k < 3; ++k) w.write(frames[static_cast<size_t>(k)][1]);
  }
  VideoFileSource::Options vo;
  vo.paths = {dir / "cam0.avi", dir / "short.avi"};
  VideoFileSource source(vo);
  ASSERT_TRUE(source.Start().ok());
  for (int k = 0; k < 3; ++k) {
    Result<FrameSet> set = source.Next();
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    EXPECT_EQ(set->frames[0].t_capture_ns, std::llround(k * 1e9 / 30));  // the file's 30 Hz
    ASSERT_TRUE(set->frames[0].ok());
    ASSERT_TRUE(set->frames[1].ok());
    EXPECT_EQ(set->frames[1].origin, dir / "short.avi" + " frame " + std::to_string(k));
    cv::Mat diff;
    cv::absdiff(set->frames[0].image, frames[static_cast<size_t>(k)][0], diff);
    EXPECT_LT(cv::mean(diff)[0], 6.0) << "MJPEG is lossy, but not that lossy";
  }
  const std::string expected =
      dir / "short.avi" + ": ended after 3 frames while " + dir / "cam0.avi" + " has frame 3";
  for (int again = 0; again < 2; ++again) {  // sticky
    const Result<FrameSet> bad = source.Next();
    EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
    EXPECT_EQ(bad.status().message(), expected);
  }
  EXPECT_EQ(source.camera_status()[1].last_error, expected);
  EXPECT_FALSE(source.camera_status()[1].connected);

  // Files of the same length end cleanly.
  VideoFileSource::Options same;
  same.paths = {dir / "cam0.avi", dir / "cam1.avi"};
  VideoFileSource both(same);
  ASSERT_TRUE(both.Start().ok());
  for (int k = 0; k < 6; ++k) ASSERT_TRUE(both.Next().ok()) << k;
  EXPECT_EQ(both.Next().status().code(), StatusCode::kOutOfRange);
}

TEST(VideoFileSource, MissingFileFailsStartNamingIt) {
  VideoFileSource::Options vo;
  vo.paths = {"/nonexistent/cam0.avi"};
  VideoFileSource source(vo);
  const Status st = source.Start();
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message(), "/nonexistent/cam0.avi: no such video file");
}

}  // namespace
}  // namespace cvbar
