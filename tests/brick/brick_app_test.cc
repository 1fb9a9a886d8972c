// The binaries against bad stores and interruptions (issue 16 items 6 and 8):
// cvbar-render given a crafted store exits 1 with one line instead of
// aborting; cvbar-brick interrupted by SIGINT/SIGTERM or out of memory leaves
// no temporary and no output behind.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "tests/brick/store_patch.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using testing_util::BinDir;
using testing_util::TempDir;

std::string ReadAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// A child with stdout and stderr in `log`, under an optional address-space
// limit (bytes, 0: none), so an allocation in it fails as on a small machine,
// optionally with SIGINT ignored (as nohup or a script's background job).
class Process {
 public:
  Process(const std::vector<std::string>& argv, const std::string& log, rlim_t as_limit = 0,
          bool ignore_sigint = false) {
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      if (ignore_sigint) signal(SIGINT, SIG_IGN);
      if (as_limit > 0) {
        const rlimit r{as_limit, as_limit};
        setrlimit(RLIMIT_AS, &r);
      }
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
  }
  ~Process() {
    if (pid_ > 0 && !done_) {
      kill(pid_, SIGKILL);
      Wait();
    }
  }
  pid_t pid() const { return pid_; }
  // True once it has ended (reaped; Wait() then returns at once).
  bool Ended() {
    if (!done_ && waitpid(pid_, &status_, WNOHANG) == pid_) done_ = true;
    return done_;
  }
  // The wait status (waitpid's).
  int Wait() {
    if (!done_) {
      while (waitpid(pid_, &status_, 0) < 0 && errno == EINTR) {
      }
      done_ = true;
    }
    return status_;
  }

 private:
  pid_t pid_ = -1;
  int status_ = 0;
  bool done_ = false;
};

// Files in `dir` whose name starts with `prefix`.
std::vector<std::string> Named(const std::string& dir, const std::string& prefix) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().rfind(prefix, 0) == 0) found.push_back(e.path().string());
  }
  return found;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  size_t at = 0;
  while (at < text.size()) {
    const size_t nl = text.find('\n', at);
    lines.push_back(text.substr(at, nl == std::string::npos ? std::string::npos : nl - at));
    if (nl == std::string::npos) break;
    at = nl + 1;
  }
  return lines;
}

// Writes a small store, then patches its header and reseals the header CRC.
std::string CraftedStore(const TempDir& dir, const std::string& name, void (*patch)(FileHeader*)) {
  const std::string path = dir / name;
  BrickWriterOptions o;
  o.brick_edge = 16;
  auto src = MakeProceduralSource(40);
  EXPECT_TRUE(WriteBrickStore(*src, path, o).ok());
  const std::string bytes = testing_util::ResealedStore(ReadAll(path), patch);
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(bytes.data(), std::streamsize(bytes.size()));
  return path;
}

// Item 6: an equal window used to reach the transfer function's
// CVBAR_CHECK (SIGABRT); a NaN window and a singular orientation the same way.
TEST(BrickApp, RenderRefusesACraftedStoreWithOneLine) {
  TempDir dir;
  struct Case {
    const char* name;
    void (*patch)(FileHeader*);
    const char* field;
  };
  const Case cases[] = {
      {"equal.cvbs", [](FileHeader* h) { h->window_low = h->window_high = 40; },
       "header field window_high: must be > window_low"},
      {"nan.cvbs", [](FileHeader* h) { h->window_high = std::nan(""); },
       "header field window_high: must be finite, got nan"},
      {"singular.cvbs", [](FileHeader* h) { std::memset(h->ras_from_index, 0, 72); },
       "header field ras_from_index: singular"},
      {"spacing.cvbs", [](FileHeader* h) { h->spacing_m[0] = 0; },
       "header field spacing_m[0]: must be finite and > 0, got 0"},
  };
  for (const Case& c : cases) {
    const std::string store = CraftedStore(dir, c.name, c.patch);
    const std::string log = dir / (std::string(c.name) + ".log");
    Process p({BinDir() + "/cvbar-render", "--volume", store, "--head", "0.02,0.01,0.6", "--frames",
               "1", "--width", "64", "--height", "48", "--sink", "null"},
              log);
    const int status = p.Wait();
    const std::string out = ReadAll(log);
    ASSERT_TRUE(WIFEXITED(status))
        << c.name << ": killed by signal " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0) << "\n"
        << out;
    EXPECT_EQ(WEXITSTATUS(status), 1) << out;
    const std::vector<std::string> lines = Lines(out);
    ASSERT_EQ(lines.size(), 1u) << out;
    EXPECT_EQ(lines[0].rfind("cvbar-render: " + store + ": " + c.field, 0), 0u) << lines[0];
  }
}

// Item 8: a signal mid-way removes the temporary, creates no output, and the
// process still ends by that signal (128 + signal in a shell).
// SIGINT inherited as ignored stays ignored: SIGINT then SIGTERM, and it is
// the SIGTERM that ends it.
TEST(BrickApp, SignalMidWayRemovesTheTemporary) {
  for (int sig : {SIGINT, SIGTERM, 0}) {
    TempDir dir;
    const std::string out = dir / "big.cvbs", log = dir / "log";
    // 1024^3 voxels: seconds of work, ~650 MB of store if it ran to the end.
    Process p({BinDir() + "/cvbar-brick", "--procedural", "1024", "--quiet", "-", out}, log, 0,
              /*ignore_sigint=*/sig == 0);
    // Mid-way: once the temporary holds a few payloads.
    bool started = false;
    for (int i = 0; i < 60000 && !started && !p.Ended(); ++i) {
      for (const std::string& t : Named(dir.path(), "big.cvbs.tmp.")) {
        std::error_code ec;
        started |= fs::file_size(t, ec) > (1u << 20);
      }
      if (!started) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ASSERT_TRUE(started) << ReadAll(log);
    if (sig == 0) {
      ASSERT_EQ(kill(p.pid(), SIGINT), 0);
      sig = SIGTERM;
    }
    ASSERT_EQ(kill(p.pid(), sig), 0);
    const int status = p.Wait();
    ASSERT_TRUE(WIFSIGNALED(status)) << "exit " << WEXITSTATUS(status) << ": " << ReadAll(log);
    EXPECT_EQ(WTERMSIG(status), sig);
    EXPECT_TRUE(Named(dir.path(), "big.cvbs.tmp.").empty()) << "signal " << sig;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_EQ(ReadAll(log), "cvbar-brick: " + out + ": interrupted, not written\n");
  }
}

// Item 8: an allocation that fails (a 4 GiB slice under a 2 GB address-space
// limit) is a one-line error with exit 1, not std::bad_alloc's abort, and the
// temporary (created before the first slice) is gone.
TEST(BrickApp, FailedAllocationIsOneLineAndExitOne) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "ASan/TSan reserve terabytes of shadow memory: no RLIMIT_AS run";
#endif
  TempDir dir;
  const std::string raw = dir / "huge.raw", out = dir / "huge.cvbs", log = dir / "log";
  {
    // Sparse: 8 GiB of zeros that take no disk.
    const int fd = open(raw.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(ftruncate(fd, off_t(65536) * 65536 * 2), 0);
    close(fd);
  }
  Process p({BinDir() + "/cvbar-brick", "--raw-dims", "65536,65536,2", "--quiet", raw, out}, log,
            rlim_t(2) << 30);
  const int status = p.Wait();
  const std::string text = ReadAll(log);
  ASSERT_TRUE(WIFEXITED(status)) << "signal " << WTERMSIG(status) << ": " << text;
  EXPECT_EQ(WEXITSTATUS(status), 1) << text;
  EXPECT_EQ(text, "cvbar-brick: " + out +
                      ": out of memory (the writer holds about N+2 slices of 4295.0 MB each, "
                      "N = 64); not written\n");
  EXPECT_TRUE(Named(dir.path(), "huge.cvbs.tmp.").empty());
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace cvbar
