// RecorderSink (--record FILE): the raw frame sets, losslessly, with the
// rig beside them as FILE.rig.yaml, readable by RecordingReader; a file it
// cannot create, or a frame that does not fit the recording, is an error
// naming it, and what was recorded before stays readable.
#include "server/trackd/recorder_sink.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>

#include "tests/temp_dir.h"
#include "tests/trackd/sink_frames.h"

namespace cvbar {
namespace {

using testing_util::SinkFrameSet;
using testing_util::SinkRig;

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

// Reads every set of the recording at path and checks it against the
// frame sets 0..count-1.
void ExpectRecording(const std::string& path, uint64_t count) {
  Result<std::unique_ptr<RecordingReader>> reader = RecordingReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  const RecordingHeader& h = (*reader)->header();
  ASSERT_EQ(h.cameras.size(), 2u);
  EXPECT_EQ(h.cameras[0].name, "left");
  EXPECT_EQ(h.cameras[1].name, "right");
  EXPECT_EQ(h.cameras[0].width, testing_util::kSinkCameraWidth);
  EXPECT_EQ(h.cameras[0].height, testing_util::kSinkCameraHeight);
  for (uint64_t seq = 0; seq < count; ++seq) {
    Result<FrameSet> set = (*reader)->Next();
    ASSERT_TRUE(set.ok()) << seq << ": " << set.status().ToString();
    const FrameSet want = SinkFrameSet(seq);
    EXPECT_EQ(set->t_capture_ns, want.t_capture_ns) << seq;
    ASSERT_EQ(set->frames.size(), 2u);
    for (int i = 0; i < 2; ++i) {
      EXPECT_TRUE(SameImage(set->frames[i].image, want.frames[i].image)) << seq << " " << i;
      EXPECT_EQ(set->frames[i].t_capture_ns, want.frames[i].t_capture_ns) << seq;
    }
  }
  EXPECT_FALSE((*reader)->Next().ok());  // and nothing more
}

TEST(RecorderSink, RecordsEveryFrameSetLosslesslyWithTheRigBeside) {
  testing_util::TempDir dir;
  const std::string path = dir / "run.cvbrec";
  RecorderSink sink(path, SinkRig());
  for (uint64_t seq = 0; seq < 3; ++seq) ASSERT_TRUE(sink.Push(SinkFrameSet(seq)).ok());
  ASSERT_TRUE(sink.Stop().ok());
  ExpectRecording(path, 3);
  Result<Rig> rig = LoadRig(path + ".rig.yaml");
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  ASSERT_EQ(rig->cameras.size(), 2u);
  EXPECT_EQ(rig->cameras[1].name, "right");
  EXPECT_EQ(rig->cameras[1].K, SinkRig().cameras[1].K);
  EXPECT_TRUE(sink.Stop().ok());  // stopped twice: nothing left to close
}

TEST(RecorderSink, NothingPushedIsNoFile) {
  testing_util::TempDir dir;
  const std::string path = dir / "run.cvbrec";
  RecorderSink sink(path, SinkRig());
  EXPECT_TRUE(sink.Stop().ok());
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".rig.yaml"));
}

TEST(RecorderSink, AFileItCannotCreateIsNamed) {
  testing_util::TempDir dir;
  const std::string path = dir / "no/such/dir/run.cvbrec";
  RecorderSink sink(path, SinkRig());
  const Status s = sink.Push(SinkFrameSet(0));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
  EXPECT_TRUE(sink.Stop().ok());
}

// A frame larger than the recording's cameras (fixed by the first set) is
// refused naming the camera; the sets before it are kept and readable.
TEST(RecorderSink, AFrameThatDoesNotFitIsRefusedAndTheRecordingKept) {
  testing_util::TempDir dir;
  const std::string path = dir / "run.cvbrec";
  RecorderSink sink(path, SinkRig());
  ASSERT_TRUE(sink.Push(SinkFrameSet(0)).ok());
  ASSERT_TRUE(sink.Push(SinkFrameSet(1)).ok());
  const Status s = sink.Push(SinkFrameSet(2, 2 * testing_util::kSinkCameraWidth));
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("left"), std::string::npos) << s.message();
  ASSERT_TRUE(sink.Stop().ok());
  ExpectRecording(path, 2);
}

}  // namespace
}  // namespace cvbar
