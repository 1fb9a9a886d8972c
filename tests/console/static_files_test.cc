// StaticFiles (server/console/static_files.h): what is served from the root
// and what is refused -- traversal, encoded or not, control bytes,
// backslashes, empty segments, hidden files, folders, symlinks out of the
// root, FIFOs, oversized files -- and the MIME types.
#include "server/console/static_files.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using testing_util::TempDir;

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

std::string ReadAll(const StaticFile& f) {
  std::string out(f.size, '\0');
  const ssize_t n = ::pread(f.fd(), out.data(), out.size(), 0);
  return n == static_cast<ssize_t>(out.size()) ? out : std::string("<short read>");
}

class StaticFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = dir_ / "root";
    std::filesystem::create_directories(root_ + "/sub");
    std::filesystem::create_directories(dir_ / "outside");
    WriteFile(root_ + "/index.html", "<html>index</html>");
    WriteFile(root_ + "/app.js", "export {};");
    WriteFile(root_ + "/sub/index.html", "<html>sub</html>");
    WriteFile(root_ + "/.secret", "hidden");
    WriteFile(root_ + "/big.bin", std::string(2048, 'x'));
    WriteFile(dir_ / "outside/passwd", "root:x:0:0");
    std::filesystem::create_symlink(dir_ / "outside/passwd", root_ + "/out.txt");
    std::filesystem::create_symlink(dir_ / "outside", root_ + "/outdir");
    std::filesystem::create_symlink("index.html", root_ + "/alias.html");
    ASSERT_EQ(::mkfifo((root_ + "/fifo.js").c_str(), 0600), 0);
  }
  TempDir dir_;
  std::string root_;
};

TEST_F(StaticFilesTest, ServesFilesAndIndexes) {
  const StaticFiles files(root_, 1024);
  StaticFile f = files.Open("/");
  ASSERT_EQ(f.status, 200) << f.error;
  EXPECT_EQ(f.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(ReadAll(f), "<html>index</html>");
  f = files.Open("/app.js");
  ASSERT_EQ(f.status, 200) << f.error;
  EXPECT_EQ(f.content_type, "text/javascript; charset=utf-8");
  EXPECT_EQ(f.size, 10u);
  f = files.Open("/sub/");
  ASSERT_EQ(f.status, 200) << f.error;
  EXPECT_EQ(ReadAll(f), "<html>sub</html>");
  // A symlink that stays inside the root is followed.
  f = files.Open("/alias.html");
  ASSERT_EQ(f.status, 200) << f.error;
  EXPECT_EQ(ReadAll(f), "<html>index</html>");
}

TEST_F(StaticFilesTest, RefusesTraversalAndOddPaths) {
  const StaticFiles files(root_, 1024);
  for (const char* path :
       {"/..", "/../outside/passwd", "/sub/../index.html", "/./index.html", "//etc/passwd",
        "/sub//index.html", "index.html", "http://host/index.html", "", "/sub\\..\\index.html",
        "/index.html\x01", "/a\x7f"}) {
    const StaticFile f = files.Open(path);
    EXPECT_EQ(f.status, 400) << "'" << path << "': " << f.error;
    EXPECT_EQ(f.fd(), -1);
  }
  EXPECT_EQ(files.Open(std::string("/index.html\0.png", 16)).status, 400);
  EXPECT_EQ(files.Open("/" + std::string(kMaxStaticPathBytes, 'a')).status, 400);
}

TEST_F(StaticFilesTest, RefusesWhatIsNotAPageInsideTheRoot) {
  const StaticFiles files(root_, 1024);
  for (const char* path : {"/.secret", "/sub/.secret", "/missing.html", "/sub", "/out.txt",
                           "/outdir/passwd", "/outdir/", "/fifo.js"}) {
    const StaticFile f = files.Open(path);
    EXPECT_EQ(f.status, 404) << path << ": " << f.error;
    EXPECT_EQ(f.fd(), -1);
    EXPECT_EQ(f.error.find(dir_.path()), std::string::npos) << "an OS path in " << f.error;
  }
  const StaticFile big = files.Open("/big.bin");
  EXPECT_EQ(big.status, 403) << big.error;
  EXPECT_EQ(StaticFiles(root_, 4096).Open("/big.bin").status, 200);
  EXPECT_EQ(kMaxStaticFileBytes, 8u << 20);
}

TEST_F(StaticFilesTest, NoRootServesNothing) {
  EXPECT_FALSE(StaticFiles().enabled());
  EXPECT_EQ(StaticFiles().Open("/index.html").status, 404);
  EXPECT_EQ(StaticFiles(dir_ / "missing").Open("/index.html").status, 404);
}

TEST(StaticFilesTypes, ByExtension) {
  EXPECT_STREQ(StaticFiles::ContentType("a.html"), "text/html; charset=utf-8");
  EXPECT_STREQ(StaticFiles::ContentType("vendor/three.module.js"),
               "text/javascript; charset=utf-8");
  EXPECT_STREQ(StaticFiles::ContentType("m.MJS"), "text/javascript; charset=utf-8");
  EXPECT_STREQ(StaticFiles::ContentType("uPlot.min.css"), "text/css; charset=utf-8");
  EXPECT_STREQ(StaticFiles::ContentType("x.png"), "image/png");
  EXPECT_STREQ(StaticFiles::ContentType("x.jpg"), "image/jpeg");
  EXPECT_STREQ(StaticFiles::ContentType("x.svg"), "image/svg+xml");
  EXPECT_STREQ(StaticFiles::ContentType("x.json"), "application/json");
  EXPECT_STREQ(StaticFiles::ContentType("x.js.map"), "application/json");
  EXPECT_STREQ(StaticFiles::ContentType("x.woff2"), "font/woff2");
  EXPECT_STREQ(StaticFiles::ContentType("x.exe"), "application/octet-stream");
  EXPECT_STREQ(StaticFiles::ContentType("dir.d/noext"), "application/octet-stream");
}

}  // namespace
}  // namespace cvbar
