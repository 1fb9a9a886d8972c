// PoseDumpSink (--dump-poses): one JSON line per frame set, streamed and
// flushed as it comes, into a fresh file; a file it cannot create or write
// is a clear error naming it, never a crash.
#include "server/trackd/pose_dump_sink.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "server/base/pose_json.h"
#include "tests/temp_dir.h"
#include "tests/trackd/sink_frames.h"

namespace cvbar {
namespace {

using testing_util::SinkFrames;
using testing_util::SinkPoses;

std::vector<std::string> Lines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(PoseDumpSink, WritesOneLinePerFrameSetAsItComes) {
  testing_util::TempDir dir;
  const std::string path = dir / "poses.jsonl";
  std::ofstream(path) << "an older run\n";  // created fresh: truncated
  Result<std::unique_ptr<PoseDumpSink>> sink = PoseDumpSink::Create(path);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  for (uint64_t seq = 0; seq < 3; ++seq) {
    ASSERT_TRUE((*sink)->Push(SinkFrames(seq).output()).ok());
    // Flushed per line: readable before the run ends.
    const std::vector<std::string> lines = Lines(path);
    ASSERT_EQ(lines.size(), seq + 1);
    EXPECT_EQ(lines.back(), PoseFrameJson(SinkPoses(seq), /*with_publish_time=*/false));
  }
  EXPECT_TRUE((*sink)->Stop().ok());
  EXPECT_EQ(Lines(path).size(), 3u);
  EXPECT_EQ(Lines(path).front().rfind("{\"seq\":0,\"t_capture_ns\":16666667,", 0), 0u)
      << Lines(path).front();
  EXPECT_EQ(Lines(path).front().find("t_publish_ns"), std::string::npos);
  // After Stop the sink refuses, naming the file; a second Stop is harmless.
  const Status late = (*sink)->Push(SinkFrames(3).output());
  EXPECT_EQ(late.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(late.message().find(path), std::string::npos) << late.message();
  EXPECT_TRUE((*sink)->Stop().ok());
  EXPECT_EQ(Lines(path).size(), 3u);
}

TEST(PoseDumpSink, AFileItCannotCreateIsNamed) {
  testing_util::TempDir dir;
  for (const std::string& path : {dir / "no/such/dir/poses.jsonl", dir.path()}) {
    Result<std::unique_ptr<PoseDumpSink>> sink = PoseDumpSink::Create(path);
    ASSERT_FALSE(sink.ok()) << path;
    EXPECT_EQ(sink.status().code(), StatusCode::kUnavailable);
    EXPECT_EQ(sink.status().message().rfind(path + ": cannot create: ", 0), 0u)
        << sink.status().message();
  }
}

// A full disk: every Push reports the failed write, naming the file, and the
// sink can still be stopped and destroyed.
TEST(PoseDumpSink, AFailedWriteIsAnErrorNamingTheFile) {
  Result<std::unique_ptr<PoseDumpSink>> sink = PoseDumpSink::Create("/dev/full");
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  for (uint64_t seq = 0; seq < 2; ++seq) {
    const Status s = (*sink)->Push(SinkFrames(seq).output());
    EXPECT_EQ(s.code(), StatusCode::kUnavailable);
    EXPECT_EQ(s.message().rfind("/dev/full: write failed: ", 0), 0u) << s.message();
  }
  const Status stop = (*sink)->Stop();  // what is left cannot land either
  if (!stop.ok()) {
    EXPECT_NE(stop.message().find("/dev/full"), std::string::npos) << stop.message();
  }
  EXPECT_EQ((*sink)->Push(SinkFrames(2).output()).code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace cvbar
