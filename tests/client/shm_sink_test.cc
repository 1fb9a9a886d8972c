// The shared-memory sink and its reader: layout, whole frames under
// concurrent reading (the seqlock), bad names and bad objects, and a real
// rendered frame read back equal to what the renderer produced.
#include "client/render/shm_sink.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <thread>

#include "client/render/volume_renderer.h"
#include "tests/client/capture_sink.h"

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
  EXPECT_EQ(ShmFrameReader::Open(name).status().code(), StatusCode::kNotFound);  // not yet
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
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(opt, std::move(v), TransferFunction::MriHead());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  StereoRigOptions rig;
  rig.width_px = 64;
  rig.height_px = 48;
  StereoFrame frame;
  ASSERT_TRUE(UpdateStereoFrame(rig, {0, 0, 0.3}, Eigen::Quaterniond::Identity(), &frame).ok());
  SceneState scene;
  scene.volume.scale = 2;
  CaptureSink capture;
  ASSERT_TRUE((*r)->RenderFrame(frame, scene, &capture).ok());
  const std::string name = UniqueName("render");
  Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create(name);
  ASSERT_TRUE(sink.ok());
  ASSERT_TRUE((*r)->RenderFrame(frame, scene, sink->get()).ok());
  Result<std::unique_ptr<ShmFrameReader>> reader = ShmFrameReader::Open(name);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  Result<ShmFrame> got = (*reader)->ReadLatest();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ASSERT_EQ(got->viewports.size(), 2u);
  for (int e = 0; e < 2; ++e) {
    EXPECT_EQ(got->viewports[e].rgba, capture.images[e]) << "eye " << e;
    EXPECT_GT(ComputeImageStats(capture.View(e)).coverage, 0.05);  // not an empty frame
  }
}

}  // namespace
}  // namespace cvbar
