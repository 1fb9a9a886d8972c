#include "server/base/status.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "server/base/file_util.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

Result<int> Half(int x) {
  if (x % 2) return InvalidArgument("x: must be even, got " + std::to_string(x));
  return x / 2;
}

Status Quarter(int x, int* out) {
  CVBAR_ASSIGN_OR_RETURN(int h, Half(x));
  CVBAR_ASSIGN_OR_RETURN(*out, Half(h));
  return OkStatus();
}

TEST(Status, ResultCarriesValueOrError) {
  EXPECT_EQ(*Half(8), 4);
  Result<int> r = Half(3);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().ToString(), "INVALID_ARGUMENT: x: must be even, got 3");
  int q = 0;
  EXPECT_TRUE(Quarter(8, &q).ok());
  EXPECT_EQ(q, 2);
  EXPECT_EQ(Quarter(6, &q).message(), "x: must be even, got 3");
}

TEST(FileUtil, WriteIsAtomicAndReadable) {
  const std::string path = testing::TempDir() + "/cvbar_atomic.txt";
  ASSERT_TRUE(WriteFileAtomic(path, "first").ok());
  ASSERT_TRUE(WriteFileAtomic(path, "second").ok());
  EXPECT_EQ(*ReadFile(path), "second");
  EXPECT_EQ(ReadFile(path + ".missing").status().code(), StatusCode::kNotFound);
  EXPECT_FALSE(WriteFileAtomic("/nonexistent-dir/x", "y").ok());
}

TEST(Log, SpecSetsLevelsPerModule) {
  ASSERT_TRUE(SetLogSpec("warn,net=debug"));
  EXPECT_TRUE(LogEnabled(LogLevel::kDebug, "net"));
  EXPECT_FALSE(LogEnabled(LogLevel::kInfo, "trackd"));
  EXPECT_TRUE(LogEnabled(LogLevel::kWarn, "trackd"));
  EXPECT_FALSE(SetLogSpec("loud"));
  ASSERT_TRUE(SetLogSpec("info"));
}

TEST(Log, TestSinkReceivesEnabledLinesOnly) {
  ASSERT_TRUE(SetLogSpec("info"));
  std::vector<std::string> lines;
  SetLogSinkForTest([&](LogLevel level, const std::string& module, const std::string& msg) {
    lines.push_back(std::to_string(static_cast<int>(level)) + " " + module + " " + msg);
  });
  CVBAR_LOG(kWarn, "vision", "frame %dx%d", 320, 240);
  CVBAR_LOG(kDebug, "vision", "not enabled");
  SetLogSinkForTest(nullptr);
  CVBAR_LOG(kInfo, "vision", "to stderr again");
  EXPECT_EQ(lines, std::vector<std::string>{"1 vision frame 320x240"});
}

}  // namespace
}  // namespace cvbar
