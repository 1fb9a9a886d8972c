// The shared-memory sink and its reader: layout, whole frames under
// concurrent reading (the seqlock), bad names and bad objects, who may take
// a name (planted, foreign, live and stale objects), the space reserved in
// /dev/shm, hostile header values under a reader, cvbar-render stopped by
// SIGTERM / SIGINT, and a real rendered frame read back equal to what the
// renderer produced.
#include "client/render/shm_sink.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "client/render/volume_renderer.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"
#include "tests/temp_dir.h"

extern char** environ;

namespace cvbar {
namespace {

std::string UniqueName(const char* what) {
  return std::string("cvbar-test-") + what + "-" + std::to_string(getpid());
}

StereoFrame FrameOf(uint64_t index, int viewports) {
  StereoFrame f;
  f.index = index;
  f.viewports.resize(viewports);
  return f;
}

// Every byte of the image is `value`.
struct Filled {
  Filled(int w, int h, uint8_t value) : width(w), height(h), bytes(size_t(4) * w * h, value) {}
  RgbaImageView View() const { return {width, height, size_t(4) * width, bytes.data()}; }
  int width, height;
  std::vector<uint8_t> bytes;
};

TEST(ShmSink, ReaderSeesTheNewestWholeFrame) {
  const std::string name = UniqueName("newest");
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  // The object exists from Create() on, empty until the first frame.
  EXPECT_EQ(ShmFrameReader::Open(name).status().code(), StatusCode::kUnavailable);
  for (uint64_t f = 0; f < 5; ++f) {
    Filled left(7, 5, uint8_t(10 + f)), right(3, 2, uint8_t(100 + f));
    const StereoFrame frame = FrameOf(f, 2);
    ASSERT_TRUE((*sink)->Consume(frame, 0, left.View()).ok());
    ASSERT_TRUE((*sink)->Consume(frame, 1, right.View()).ok());
    ASSERT_TRUE((*sink)->EndFrame(frame).ok());
  }
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  Result<ShmFrame> got = (*reader)->ReadLatest();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->frame_index, 4u);
  ASSERT_EQ(got->viewports.size(), 2u);
  EXPECT_EQ(got->viewports[0].width, 7);
  EXPECT_EQ(got->viewports[1].height, 2);
  EXPECT_EQ(got->viewports[0].rgba, Filled(7, 5, 14).bytes);
  EXPECT_EQ(got->viewports[1].rgba, Filled(3, 2, 104).bytes);

  // A viewport that changes size is refused, naming it.
  Filled big(8, 5, 0);
  Status s = (*sink)->Consume(FrameOf(5, 2), 0, big.View());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("viewport 0 changed size"), std::string::npos) << s.ToString();

  sink->reset();  // unlinks
  EXPECT_EQ(ShmFrameReader::Open(name).status().code(), StatusCode::kNotFound);
}

// A reader copying while the renderer writes never sees a torn frame: every
// frame it gets is uniformly filled with its own index.
TEST(ShmSink, ConcurrentReadsAreNeverTorn) {
  const std::string name = UniqueName("torn");
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok());
  auto write = [&](uint64_t f) {
    Filled a(256, 256, uint8_t(f)), b(256, 256, uint8_t(f));
    const StereoFrame frame = FrameOf(f, 2);
    ASSERT_TRUE((*sink)->Consume(frame, 0, a.View()).ok());
    ASSERT_TRUE((*sink)->Consume(frame, 1, b.View()).ok());
    ASSERT_TRUE((*sink)->EndFrame(frame).ok());
  };
  write(0);
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok());
  std::atomic<bool> done{false};
  int whole = 0, torn = 0;
  std::thread t([&] {
    while (!done.load()) {
      Result<ShmFrame> f = (*reader)->ReadLatest();
      if (!f.ok()) continue;  // overwritten during every attempt: retried
      bool uniform = true;
      for (const auto& v : f->viewports)
        for (uint8_t x : v.rgba) uniform = uniform && x == uint8_t(f->frame_index);
      ++(uniform ? whole : torn);
    }
  });
  for (uint64_t f = 1; f <= 400; ++f) write(f);
  done = true;
  t.join();
  EXPECT_GT(whole, 0);
  EXPECT_EQ(torn, 0);
}

TEST(ShmSink, BadNamesAndObjectsAreRefused) {
  for (const char* bad : {"", "a/b", "../x", ".hidden", "sp ace"}) {
    Result<std::unique_ptr<ShmSink>> s = ShmSink::Create(bad);
    EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument) << bad;
  }
  // An object that is not a frame buffer.
  const std::string name = UniqueName("garbage");
  const int fd = shm_open(("/" + name).c_str(), O_RDWR | O_CREAT | O_TRUNC, 0600);
  ASSERT_GE(fd, 0);
  std::vector<uint8_t> junk(8192, 0xAB);
  ASSERT_EQ(write(fd, junk.data(), junk.size()), ssize_t(junk.size()));
  close(fd);
  Result<std::unique_ptr<ShmFrameReader>> r = ShmFrameReader::Open(name);
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status().ToString();
  shm_unlink(("/" + name).c_str());
}

// A rendered stereo frame through the sink equals the renderer's images.
TEST(ShmSink, RenderedFrameArrivesIntact) {
  Volume v;
  v.dims = {16, 16, 16};
  v.spacing_m = Eigen::Vector3d::Constant(0.005);
  v.voxels.resize(v.voxel_count());
  for (size_t i = 0; i < v.voxels.size(); ++i) v.voxels[i] = uint8_t(i * 7);
  RendererOptions opt;
  opt.width_px = 64;
  opt.height_px = 48;
  std::unique_ptr<VolumeRenderer> r = MakeRenderer(opt, std::move(v), TransferFunction::MriHead());
  ASSERT_TRUE(r);
  const StereoFrame frame = MakeStereoFrame(TestRig(64, 48), {0, 0, 0.3});
  ASSERT_EQ(frame.viewports.size(), 2u);
  SceneState scene;
  scene.volume.scale = 2;
  CaptureSink capture;
  ASSERT_TRUE(r->RenderFrame(frame, scene, &capture).ok());
  const std::string name = UniqueName("render");
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok());
  ASSERT_TRUE(r->RenderFrame(frame, scene, sink->get()).ok());
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  Result<ShmFrame> got = (*reader)->ReadLatest();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ASSERT_EQ(got->viewports.size(), 2u);
  for (int e = 0; e < 2; ++e) {
    const ShmFrame::View& view = got->viewports[e];
    EXPECT_TRUE(ImagesMatch("shm_eye" + std::to_string(e),
                            ViewOf(view.rgba, view.width, view.height), capture.View(e),
                            {.max_diff = 0}));
    EXPECT_GT(ComputeImageStats(capture.View(e)).coverage, 0.05);  // not an empty frame
  }
}

std::string DevShm(const std::string& name) { return "/dev/shm/" + name; }

// Writes frames 0..count-1 of two viewports (7x5 and 3x2) filled with the
// frame index; the first error.
Status WriteFrames(ShmSink* sink, uint64_t first, uint64_t count) {
  for (uint64_t f = first; f < first + count; ++f) {
    Filled left(7, 5, uint8_t(f)), right(3, 2, uint8_t(f));
    const StereoFrame frame = FrameOf(f, 2);
    CVBAR_RETURN_IF_ERROR(sink->Consume(frame, 0, left.View()));
    CVBAR_RETURN_IF_ERROR(sink->Consume(frame, 1, right.View()));
    CVBAR_RETURN_IF_ERROR(sink->EndFrame(frame));
  }
  return OkStatus();
}

// Plants /NAME with `mode` holding `bytes`; true on success.
bool Plant(const std::string& name, mode_t mode, const std::string& bytes) {
  const int fd = shm_open(("/" + name).c_str(), O_RDWR | O_CREAT | O_EXCL, 0600);
  if (fd < 0) return false;
  const bool ok =
      fchmod(fd, mode) == 0 && write(fd, bytes.data(), bytes.size()) == ssize_t(bytes.size());
  close(fd);
  return ok;
}

std::string Contents(const std::string& name) {
  std::ifstream in(DevShm(name), std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The sink creates the object exclusively at Create(), mode 0600 whatever
// the umask, owned by us.
TEST(ShmSink, CreatesAPrivateObjectAtOnce) {
  const std::string name = UniqueName("private");
  const mode_t old_umask = umask(0);
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  umask(old_umask);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  struct stat st;
  ASSERT_EQ(stat(DevShm(name).c_str(), &st), 0);  // the name is held before the first frame
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  EXPECT_EQ(st.st_uid, geteuid());
  ASSERT_TRUE(WriteFrames(sink->get(), 0, 1).ok());
  ASSERT_EQ(stat(DevShm(name).c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  sink->reset();
  EXPECT_FALSE(std::filesystem::exists(DevShm(name)));
}

// A name planted with a wide mode is refused, and left exactly as it was
// (neither truncated nor written): frames never go where others can read or
// change them.
TEST(ShmSink, RefusesAPlantedWorldWritableObject) {
  const std::string name = UniqueName("planted");
  const std::string planted = "CVSM planted by someone else";
  ASSERT_TRUE(Plant(name, 0666, planted));
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  // (A sink that takes the name at its first frame must refuse it there.)
  const Status s = sink.ok() ? WriteFrames(sink->get(), 0, 1) : sink.status();
  EXPECT_EQ(s.code(), StatusCode::kPermissionDenied) << s.ToString();
  EXPECT_EQ(s.message(), "shm sink: " + DevShm(name) +
                             " exists with mode 0666 (others may read or write it): not reused; "
                             "remove it or choose another --out");
  sink = Status(StatusCode::kCancelled, "dropped");  // a sink's destructor leaves it too
  struct stat st;
  ASSERT_EQ(stat(DevShm(name).c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0666u);
  EXPECT_EQ(Contents(name), planted);
  shm_unlink(("/" + name).c_str());
}

// An object of another user is refused even when its mode is private (here
// root gives one to nobody; other users cannot make one).
TEST(ShmSink, RefusesAnObjectOfAnotherUser) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to plant an object owned by another user";
  const std::string name = UniqueName("foreign");
  ASSERT_TRUE(Plant(name, 0600, "CVSM"));
  ASSERT_EQ(chown(DevShm(name).c_str(), 65534, 65534), 0);
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  const Status s = sink.ok() ? WriteFrames(sink->get(), 0, 1) : sink.status();
  EXPECT_EQ(s.code(), StatusCode::kPermissionDenied) << s.ToString();
  EXPECT_NE(s.message().find("belongs to uid 65534"), std::string::npos) << s.ToString();
  sink = Status(StatusCode::kCancelled, "dropped");
  EXPECT_EQ(Contents(name), "CVSM");
  shm_unlink(("/" + name).c_str());
}

// A second renderer on a live name is refused; the first one's frames and
// object are untouched, and its end removes the object.
TEST(ShmSink, ASecondSinkOnALiveNameIsRefused) {
  const std::string name = UniqueName("live");
  Result<std::unique_ptr<ShmSink>> first = ShmSink::Create(name);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  ASSERT_TRUE(WriteFrames(first->get(), 0, 2).ok());
  {
    Result<std::unique_ptr<ShmSink>> second = ShmSink::Create(name);
    const Status s = second.ok() ? WriteFrames(second->get(), 100, 1) : second.status();
    EXPECT_EQ(s.code(), StatusCode::kAlreadyExists) << s.ToString();
    EXPECT_EQ(s.message(), "shm sink: " + DevShm(name) +
                               " exists and another renderer is writing it (choose another --out)");
  }
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  Result<ShmFrame> got = (*reader)->ReadLatest();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->frame_index, 1u);
  first->reset();
  EXPECT_FALSE(std::filesystem::exists(DevShm(name)));
}

// A frame buffer of ours that a crashed renderer left (0600, magic, no lock)
// is replaced by a fresh object; an object of ours that is not a frame
// buffer is refused and left alone.
TEST(ShmSink, AStaleFrameBufferOfOursIsReplaced) {
  const std::string name = UniqueName("stale");
  ASSERT_TRUE(Plant(name, 0600, std::string("CVSM") + std::string(60, '\0')));
  struct stat before, after;
  ASSERT_EQ(stat(DevShm(name).c_str(), &before), 0);
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  ASSERT_TRUE(WriteFrames(sink->get(), 0, 1).ok());
  ASSERT_EQ(stat(DevShm(name).c_str(), &after), 0);
  EXPECT_NE(after.st_ino, before.st_ino);  // a new object, not the old one reused
  EXPECT_EQ(after.st_mode & 07777, 0600u);
  sink->reset();

  const std::string other = UniqueName("not-ours");
  ASSERT_TRUE(Plant(other, 0600, "another program's data"));
  Result<std::unique_ptr<ShmSink>> refused = ShmSink::Create(other);
  const Status s = refused.ok() ? WriteFrames(refused->get(), 0, 1) : refused.status();
  EXPECT_EQ(s.code(), StatusCode::kAlreadyExists) << s.ToString();
  EXPECT_NE(s.message().find("is not a cvbar-render frame buffer: not removed"), std::string::npos)
      << s.ToString();
  refused = Status(StatusCode::kCancelled, "dropped");
  EXPECT_EQ(Contents(other), "another program's data");
  shm_unlink(("/" + other).c_str());
}

// Mounts a private tmpfs with `options` on /dev/shm for this process alone
// (a new mount namespace, made private first so nothing propagates to the
// machine's /dev/shm). Only system calls: safe right after fork().
bool PrivateDevShm(const char* options) {
  return unshare(CLONE_NEWNS) == 0 &&
         mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) == 0 &&
         mount("tmpfs", "/dev/shm", "tmpfs", 0, options) == 0;
}

bool CanMountPrivateDevShm(const char* options) {
  const pid_t pid = fork();
  if (pid == 0) _exit(PrivateDevShm(options) ? 0 : 1);
  int status = 0;
  return pid > 0 && waitpid(pid, &status, 0) == pid && WIFEXITED(status) &&
         WEXITSTATUS(status) == 0;
}

// A /dev/shm too small for the frames is a one-line error at the first frame
// (the space is reserved), not a SIGBUS when a later frame's slot is first
// written. Run in a child with its own 256 KiB /dev/shm: 3 slots of two
// 128x128 viewports need 388 KiB.
TEST(ShmSink, AFrameThatDoesNotFitDevShmIsAnErrorNotSigbus) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  static const char kOptions[] = "size=256k,mode=1777";
  if (!CanMountPrivateDevShm(kOptions))
    GTEST_SKIP() << "cannot mount a private tmpfs on /dev/shm here (needs CAP_SYS_ADMIN)";
  // In the child: exits 0 when a frame is refused with kResourceExhausted.
  auto fill_small_dev_shm = [] {
    if (!PrivateDevShm(kOptions)) std::_Exit(3);
    Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create("cvbar-test-full");
    if (!sink.ok()) std::_Exit(4);
    for (uint64_t f = 0; f < 3; ++f) {
      Filled a(128, 128, 1), b(128, 128, 2);
      const StereoFrame frame = FrameOf(f, 2);
      Status s = (*sink)->Consume(frame, 0, a.View());
      if (s.ok()) s = (*sink)->Consume(frame, 1, b.View());
      if (s.ok()) s = (*sink)->EndFrame(frame);
      if (!s.ok()) {
        std::fprintf(stderr, "%s\n", s.message().c_str());
        std::_Exit(s.code() == StatusCode::kResourceExhausted ? 0 : 5);
      }
    }
    std::_Exit(6);  // three frames written into space that was never there
  };
  EXPECT_EXIT(
      fill_small_dev_shm(), ::testing::ExitedWithCode(0),
      "shm sink: /dev/shm/cvbar-test-full: cannot reserve 388 KiB for 3 frames: No space left "
      "on device, 256 KiB free");
}

// A writer (here the test, through its own read-write mapping) that puts
// hostile values into the header after the reader opened it gets an error
// from ReadLatest, never an out-of-bounds read; each value restored, reading
// works again.
TEST(ShmFrameReader, HostileHeaderValuesAreErrorsNotCrashes) {
  const std::string name = UniqueName("hostile");
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  ASSERT_TRUE(WriteFrames(sink->get(), 0, 2).ok());
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  ASSERT_TRUE((*reader)->ReadLatest().ok());

  const int fd = shm_open(("/" + name).c_str(), O_RDWR, 0);
  ASSERT_GE(fd, 0);
  struct stat st;
  ASSERT_EQ(fstat(fd, &st), 0);
  const size_t bytes = size_t(st.st_size);
  uint8_t* b =
      static_cast<uint8_t*>(mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  ASSERT_NE(b, MAP_FAILED);
  auto get32 = [&](size_t at) {
    uint32_t v;
    std::memcpy(&v, b + at, 4);
    return v;
  };
  const uint32_t header = get32(8), slot_bytes = get32(20), width0 = get32(64), stride0 = get32(72),
                 offset1 = get32(64 + 16 + 12);
  ASSERT_EQ(bytes, size_t(header) + 3 * size_t(slot_bytes));
  struct Case {
    const char* what;
    size_t at;       // byte offset in the header
    uint64_t value;  // written as 4 bytes, or 8 at offset 24 (latest)
  };
  const Case cases[] = {
      {"magic", 0, 0x58585858},
      {"version", 4, 2},
      {"header bytes 0", 8, 0},
      {"header bytes unaligned", 8, header + 4},
      {"header bytes huge", 8, 0xFFFFF000u},
      {"header bytes at the end", 8, bytes},
      {"slot count 0", 12, 0},
      {"slot count 4", 12, 4},
      {"slot count huge", 12, 0xFFFFFFFFu},
      {"viewport count 0", 16, 0},
      {"viewport count 17", 16, 17},
      {"viewport count huge", 16, 0xFFFFFFFFu},
      {"slot bytes 0", 20, 0},
      {"slot bytes 8", 20, 8},
      {"slot bytes + 8", 20, slot_bytes + 8},
      {"slot bytes huge", 20, 0xFFFFFFF8u},
      {"latest 4", 24, 4},
      {"latest huge", 24, ~uint64_t(0)},
      {"width 0", 64, 0},
      {"width above the stride", 64, width0 + 1},
      {"width huge", 64, 0x7FFFFFFFu},
      {"height huge", 68, 0xFFFFFFFFu},
      {"height beyond the slot", 68, slot_bytes / stride0 + 1},
      {"stride 0", 72, 0},
      {"stride huge", 72, 0xFFFFFFFFu},
      {"stride beyond the slot", 72, slot_bytes},
      {"offset 0", 76, 0},
      {"offset huge", 76, 0xFFFFFFF0u},
      {"offset at the slot's end", 76, slot_bytes - 4},
      {"viewport 1 offset beyond", 64 + 16 + 12, offset1 + slot_bytes},
  };
  for (const Case& c : cases) {
    uint8_t saved[8];
    const size_t n = c.at == 24 ? 8 : 4;
    std::memcpy(saved, b + c.at, n);
    if (n == 8) {
      std::memcpy(b + c.at, &c.value, 8);
    } else {
      const uint32_t v = static_cast<uint32_t>(c.value);
      std::memcpy(b + c.at, &v, 4);
    }
    Result<ShmFrame> got = (*reader)->ReadLatest();
    EXPECT_EQ(got.status().code(), StatusCode::kDataLoss)
        << c.what << ": " << got.status().ToString();
    EXPECT_EQ(got.status().message().find('\n'), std::string::npos) << c.what;
    std::memcpy(b + c.at, saved, n);
    EXPECT_TRUE((*reader)->ReadLatest().ok()) << c.what << " restored";
  }
  // An object that shrinks under the reader: an error, not a SIGBUS.
  ASSERT_EQ(ftruncate(fd, header), 0);
  Result<ShmFrame> shrunk = (*reader)->ReadLatest();
  EXPECT_EQ(shrunk.status().code(), StatusCode::kDataLoss) << shrunk.status().ToString();
  EXPECT_NE(shrunk.status().message().find("shrank"), std::string::npos);
  munmap(b, bytes);
  close(fd);
}

// Objects that a reader must not open as frames: one with open permissions,
// one not yet set up.
TEST(ShmFrameReader, RefusesWideModesAndWaitsForTheMagic) {
  const std::string wide = UniqueName("wide");
  ASSERT_TRUE(Plant(wide, 0666, std::string(8192, '\0')));
  EXPECT_EQ(ShmFrameReader::Open(wide).status().code(), StatusCode::kPermissionDenied);
  shm_unlink(("/" + wide).c_str());
  const std::string early = UniqueName("early");
  ASSERT_TRUE(Plant(early, 0600, std::string(8192, '\0')));
  EXPECT_EQ(ShmFrameReader::Open(early).status().code(), StatusCode::kUnavailable);
  shm_unlink(("/" + early).c_str());
}

// A cvbar-render writing 32x24 stereo frames of a 16^3 raw volume into
// /dev/shm/NAME for ever, its output in `log`.
class Renderer {
 public:
  Renderer(const testing_util::TempDir& dir, const std::string& name) : log_(dir / "log") {
    const char* bin_dir = std::getenv("CVBAR_BIN_DIR");
    const std::string render = std::string(bin_dir ? bin_dir : "build/bin") + "/cvbar-render";
    const std::string volume = dir / "v.raw";
    if (!std::filesystem::exists(volume)) {
      std::ofstream out(volume, std::ios::binary);
      for (int i = 0; i < 16 * 16 * 16; ++i) out.put(char((i * 37) % 251));
    }
    std::vector<std::string> args = {render,       "--head",   "0,0,0.6",   "--volume", volume,
                                     "--raw-dims", "16,16,16", "--width",   "32",       "--height",
                                     "24",         "--frames", "100000000", "--sink",   "shm",
                                     "--out",      name};
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid_, render.c_str(), &fa, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
    // Rendering once a whole frame is in the object (up to 2 minutes).
    for (int i = 0; i < 1200 && !rendering_ && Running(); ++i) {
      Result<std::unique_ptr<ShmFrameReader>> r = ShmFrameReader::Open(name);
      rendering_ = r.ok() && (*r)->ReadLatest().ok();
      if (!rendering_) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  ~Renderer() { Signal(SIGKILL); }
  bool rendering() const { return rendering_; }
  // Sends `signo` and waits up to 30 s for the exit; its wait status, -1
  // when it did not end (it is killed then).
  int Signal(int signo) {
    if (!Running()) return status_;
    kill(pid_, signo);
    for (int i = 0; i < 600 && Running(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (!Running()) return status_;
    kill(pid_, SIGKILL);
    waitpid(pid_, &status_, 0);
    pid_ = -1;
    return -1;
  }
  std::string Log() const {
    std::ifstream in(log_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

 private:
  bool Running() {
    if (pid_ > 0 && waitpid(pid_, &status_, WNOHANG) == pid_) pid_ = -1;
    return pid_ > 0;
  }
  std::string log_;
  pid_t pid_ = -1;
  int status_ = -1;
  bool rendering_ = false;
};

// cvbar-render stopped by SIGTERM or SIGINT closes its sink: /dev/shm/NAME
// is gone and the exit status is 128 + the signal, with one line saying so.
TEST(ShmSink, RendererStoppedBySignalRemovesTheObject) {
  testing_util::TempDir dir;
  for (int signo : {SIGTERM, SIGINT}) {
    const std::string name = UniqueName("signal") + "-" + std::to_string(signo);
    Renderer renderer(dir, name);
    ASSERT_TRUE(renderer.rendering()) << renderer.Log();
    const int status = renderer.Signal(signo);
    const std::string log = renderer.Log();
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 128 + signo)
        << "signal " << signo << ": wait status " << status << "\n"
        << log;
    EXPECT_NE(log.find(std::string("cvbar-render: ") + strsignal(signo) + ": stopped after "),
              std::string::npos)
        << log;
    EXPECT_FALSE(std::filesystem::exists(DevShm(name))) << "left behind after signal " << signo;
    shm_unlink(("/" + name).c_str());
  }
}

// SIGKILL leaves the object behind (nothing runs); the next sink on the name
// finds it unlocked, ours and a frame buffer, and replaces it.
TEST(ShmSink, AnObjectLeftByAKilledRendererIsReplaced) {
  testing_util::TempDir dir;
  const std::string name = UniqueName("killed");
  {
    Renderer renderer(dir, name);
    ASSERT_TRUE(renderer.rendering()) << renderer.Log();
    const int status = renderer.Signal(SIGKILL);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << status;
  }
  ASSERT_TRUE(std::filesystem::exists(DevShm(name)));
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  ASSERT_TRUE(WriteFrames(sink->get(), 0, 1).ok());
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  Result<ShmFrame> got = (*reader)->ReadLatest();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->viewports[0].width, 7);  // the new sink's frame, not the renderer's 32x24
  sink->reset();
  EXPECT_FALSE(std::filesystem::exists(DevShm(name)));
}

}  // namespace
}  // namespace cvbar
