#include "server/base/file_util.h"

#include <dirent.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <set>
#include <string>

namespace cvbar {
namespace {

// A fresh empty folder per test, removed afterwards.
class FileUtilTest : public testing::Test {
 protected:
  void SetUp() override {
    std::string templ = testing::TempDir() + "/cvbar_file_util_XXXXXX";
    ASSERT_NE(mkdtemp(templ.data()), nullptr);
    dir_ = templ;
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // Names in the folder, "." and ".." left out.
  std::set<std::string> Entries() const {
    std::set<std::string> names;
    for (const auto& e : std::filesystem::directory_iterator(dir_)) {
      names.insert(e.path().filename().string());
    }
    return names;
  }

  std::string dir_;
};

mode_t ModeOf(const std::string& path) {
  struct stat st;
  EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
  return st.st_mode & 07777;
}

TEST_F(FileUtilTest, KeepsTheOldFilesMode) {
  const std::string path = dir_ + "/secret.yaml";
  ASSERT_TRUE(WriteFileAtomic(path, "first").ok());
  ASSERT_EQ(::chmod(path.c_str(), 0600), 0);
  ASSERT_TRUE(WriteFileAtomic(path, "second").ok());
  EXPECT_EQ(ModeOf(path), 0600u);
  EXPECT_EQ(*ReadFile(path), "second");
}

TEST_F(FileUtilTest, NewFileGetsTheUmaskMode) {
  const mode_t old_mask = ::umask(027);
  const Status s = WriteFileAtomic(dir_ + "/new.txt", "x");
  ::umask(old_mask);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(ModeOf(dir_ + "/new.txt"), 0640u);
}

TEST_F(FileUtilTest, SymlinkAtThePredictableTemporaryNameIsNotFollowed) {
  const std::string victim = dir_ + "/victim";
  ASSERT_TRUE(WriteFileAtomic(victim, "precious").ok());
  const std::string path = dir_ + "/out.txt";
  // The name the old implementation used; an attacker can plant it.
  const std::string planted = path + ".tmp." + std::to_string(getpid());
  ASSERT_EQ(::symlink(victim.c_str(), planted.c_str()), 0);

  ASSERT_TRUE(WriteFileAtomic(path, "payload").ok());
  EXPECT_EQ(*ReadFile(victim), "precious");
  EXPECT_EQ(*ReadFile(path), "payload");
  EXPECT_FALSE(std::filesystem::is_symlink(path));
  EXPECT_TRUE(std::filesystem::is_symlink(planted));
}

TEST_F(FileUtilTest, NoTemporaryLeftAfterSuccessOrFailure) {
  const std::string path = dir_ + "/a.txt";
  ASSERT_TRUE(WriteFileAtomic(path, "one").ok());
  ASSERT_TRUE(WriteFileAtomic(path, "two").ok());
  EXPECT_EQ(Entries(), std::set<std::string>{"a.txt"});

  const Status s =
      WriteFileAtomic(path, "three", [](const std::string&) { return InvalidArgument("bad"); });
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(Entries(), std::set<std::string>{"a.txt"});
}

TEST_F(FileUtilTest, FailingValidatorKeepsTheOldContents) {
  const std::string path = dir_ + "/rig.yaml";
  ASSERT_TRUE(WriteFileAtomic(path, "cameras: []\n").ok());
  std::string seen_path, seen_bytes;
  const Status s = WriteFileAtomic(path, "cameras: [", [&](const std::string& written) {
    seen_path = written;
    seen_bytes = *ReadFile(written);
    return InvalidArgument(written + ": line 1: unterminated list");
  });
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message().rfind(path + ": not replaced: ", 0), 0u) << s.message();
  EXPECT_NE(s.message().find("unterminated list"), std::string::npos) << s.message();
  // The validator saw the new bytes, in a different file in the same folder.
  EXPECT_EQ(seen_bytes, "cameras: [");
  EXPECT_NE(seen_path, path);
  EXPECT_EQ(std::filesystem::path(seen_path).parent_path(), std::filesystem::path(dir_));
  EXPECT_EQ(*ReadFile(path), "cameras: []\n");
}

TEST_F(FileUtilTest, PassingValidatorReplaces) {
  const std::string path = dir_ + "/v.txt";
  ASSERT_TRUE(WriteFileAtomic(path, "old").ok());
  const Status s = WriteFileAtomic(path, "new", [](const std::string& written) {
    Result<std::string> r = ReadFile(written);
    if (!r.ok()) return r.status();
    return *r == "new" ? OkStatus() : InvalidArgument("wrong bytes");
  });
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(*ReadFile(path), "new");
  EXPECT_EQ(Entries(), std::set<std::string>{"v.txt"});
}

TEST_F(FileUtilTest, MissingFolderFailsNamingThePath) {
  const std::string path = dir_ + "/no/such/folder/x.txt";
  const Status s = WriteFileAtomic(path, "y");
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
  EXPECT_TRUE(Entries().empty());
}

// /dev/zero reports st_size 0 and never ends: the read must stop at the
// limit instead of growing until the process runs out of memory.
TEST_F(FileUtilTest, ReadFileStopsAtTheLimitOnAnEndlessDevice) {
  const Result<std::string> r = ReadFile("/dev/zero");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(r.status().message(),
            "/dev/zero: larger than " + std::to_string(kDefaultMaxFileBytes) + " bytes");
  const Result<std::string> small = ReadFile("/dev/zero", 1000);
  EXPECT_EQ(small.status().message(), "/dev/zero: larger than 1000 bytes");
}

TEST_F(FileUtilTest, ReadFileTakesExactlyTheLimitAndRefusesOneByteMore) {
  const std::string path = dir_ + "/big.txt";
  ASSERT_TRUE(WriteFileAtomic(path, std::string(200'000, 'x')).ok());
  const Result<std::string> whole = ReadFile(path, 200'000);
  ASSERT_TRUE(whole.ok()) << whole.status().ToString();
  EXPECT_EQ(whole->size(), 200'000u);
  const Result<std::string> over = ReadFile(path, 199'999);
  EXPECT_EQ(over.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(over.status().message(), path + ": larger than 199999 bytes");
  // The default limit applies too: a file just past it is refused.
  ASSERT_TRUE(WriteFileAtomic(path, std::string(kDefaultMaxFileBytes + 1, 'y')).ok());
  EXPECT_EQ(ReadFile(path).status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(ReadFile(dir_ + "/missing").status().code(), StatusCode::kNotFound);
}

// ReadFd is the bound ReadFile (and the token file) use, on a descriptor
// the caller opened: to the end, at most max_bytes, errors naming `name`.
TEST_F(FileUtilTest, ReadFdReadsToTheEndWithinTheLimitAndNamesTheSource) {
  int p[2];
  ASSERT_EQ(::pipe(p), 0);  // not a file: no size to trust, only what read returns
  ASSERT_EQ(::write(p[1], "hello", 5), 5);
  ::close(p[1]);
  const Result<std::string> whole = ReadFd(p[0], 5, "the pipe");
  ::close(p[0]);
  ASSERT_TRUE(whole.ok()) << whole.status().ToString();
  EXPECT_EQ(*whole, "hello");

  ASSERT_EQ(::pipe(p), 0);
  ASSERT_EQ(::write(p[1], "hello!", 6), 6);
  const Result<std::string> over = ReadFd(p[0], 5, "the pipe");  // stops before the writer ends
  ::close(p[0]);
  ::close(p[1]);
  EXPECT_EQ(over.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(over.status().message(), "the pipe: larger than 5 bytes");

  const int zero = ::open("/dev/zero", O_RDONLY | O_CLOEXEC);
  ASSERT_GE(zero, 0);
  EXPECT_EQ(ReadFd(zero, 1000, "zeros").status().message(), "zeros: larger than 1000 bytes");
  ::close(zero);
  // Read from the current offset: a caller that read a header first.
  const std::string path = dir_ + "/offset.txt";
  ASSERT_TRUE(WriteFileAtomic(path, "headbody").ok());
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::lseek(fd, 4, SEEK_SET), 4);
  EXPECT_EQ(*ReadFd(fd, 4, path), "body");
  ::close(fd);
  const Result<std::string> bad = ReadFd(fd, 4, path);  // closed now
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(bad.status().message().rfind(path + ": read failed: ", 0), 0u)
      << bad.status().message();
}

}  // namespace
}  // namespace cvbar
