// Rendering a brick store through PagedVolumeSource (atlas, page table,
// in-shader fallback) against the TextureVolumeSource rendering of the same
// volume, on the local Vulkan device (lavapipe in CI).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "client/brick/brick_levels.h"
#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "client/render/paged_volume_source.h"
#include "client/render/render_app.h"
#include "client/render/volume_renderer.h"
#include "client/volume/transfer_function.h"
#include "tests/render/capture_sink.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

constexpr int kW = 128, kH = 96;
constexpr int kEdge = 16;  // brick edge N

// A ball of smooth shells (values 0..230): structure in every brick.
Volume BallVolume(int size) {
  Volume v;
  v.dims = {size, size, size};
  v.voxels.resize(v.voxel_count());
  const double c = 0.5 * size;
  for (int z = 0; z < size; ++z)
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x) {
        const double r = std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c));
        const double val = r < 0.45 * size ? 130 + 100 * std::sin(0.35 * r + 0.2 * x) : 0;
        v.voxels[x + size * (y + size * size_t(z))] = uint8_t(std::clamp(val, 0.0, 255.0));
      }
  v.source = "ball";
  return v;
}

// Stripes along x: 255 in the second half of every 2N voxels, 0 elsewhere
// (a sharp edge on every brick border of level 0).
Volume StripeVolume(int size) {
  Volume v;
  v.dims = {size, size, size};
  v.voxels.resize(v.voxel_count());
  for (int z = 0; z < size; ++z)
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x)
        v.voxels[x + size * (y + size * size_t(z))] = (x % (2 * kEdge)) >= kEdge ? 255 : 0;
  v.source = "stripes";
  return v;
}

// No black/white classification: every brick keeps its voxels, so the store
// holds exactly the volume and the paged image can match the texture's.
std::string WriteStore(const Volume& v, const std::string& name) {
  const std::string path = ::testing::TempDir() + "/" + name + ".cvbs";
  BrickWriterOptions wo;
  wo.brick_edge = kEdge;
  wo.black = 0;
  wo.white = 1;
  Result<BrickWriteStats> st = WriteBrickStore(*MakeVolumeSource(v), path, wo);
  EXPECT_TRUE(st.ok()) << st.status().ToString();
  return path;
}

TransferFunction Ramp() {
  return TransferFunction::FromPoints(
      {{0.0, {0, 0, 0, 0}}, {0.15, {0.2f, 0.1f, 0.0f, 0}}, {1.0, {1, 0.9f, 0.7f, 0.25f}}});
}

RendererOptions Options() {
  RendererOptions opt;
  opt.width_px = kW;
  opt.height_px = kH;
  return opt;
}

StereoFrame Frame() {
  StereoRigOptions rig;
  rig.canvas = CanvasGeometry::Centered(0.4, 0.3);
  rig.width_px = kW;
  rig.height_px = kH;
  StereoFrame frame;
  EXPECT_TRUE(
      UpdateStereoFrame(rig, {0.02, 0.01, 0.6}, Eigen::Quaterniond::Identity(), &frame).ok());
  return frame;
}

SceneState Scene() {
  SceneState s;
  s.volume.scale = 2.0;  // 96 mm -> 0.19 m: most of the canvas
  s.volume.world_from_volume = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.3, 1, 0.2).normalized());
  return s;
}

std::unique_ptr<VolumeRenderer> TextureRenderer(Volume v) {
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(Options(), std::move(v), Ramp());
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? std::move(r).value() : nullptr;
}

// The paged renderer; *src points at its source (owned by the renderer).
Result<std::unique_ptr<VolumeRenderer>> PagedRenderer(const std::string& path,
                                                      PagedVolumeOptions po,
                                                      PagedVolumeSource** src) {
  Result<std::unique_ptr<BrickStore>> opened = BrickStore::Open(path);
  if (!opened.ok()) return opened.status();
  std::shared_ptr<const BrickStore> store(std::move(opened).value());
  return VolumeRenderer::Create(
      Options(),
      [&](const VulkanDevice& device) -> Result<std::unique_ptr<VolumeSource>> {
        CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PagedVolumeSource> p,
                               PagedVolumeSource::Create(device, store, po));
        *src = p.get();
        return std::unique_ptr<VolumeSource>(std::move(p));
      },
      Ramp());
}

std::vector<uint8_t> Render(VolumeRenderer& r) {
  CaptureSink sink;
  Status s = r.RenderFrame(Frame(), Scene(), &sink);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return s.ok() ? sink.images[0] : std::vector<uint8_t>();
}

// Frames until the source reports nothing missing (the cache finishes its
// loads between frames), at most max_frames; returns the last image.
std::vector<uint8_t> RenderUntilComplete(VolumeRenderer& r, PagedVolumeSource& src, int max_frames,
                                         int* frames, const PagedVolumeOptions& po) {
  std::vector<uint8_t> image;
  for (*frames = 0; *frames < max_frames; ++*frames) {
    image = Render(r);
    const PagedVolumeStats st = src.stats();
    // (f) budgets hold on every frame.
    EXPECT_LE(st.gpu_bytes, st.gpu_budget_bytes);
    EXPECT_LE(st.ram_peak_bytes, po.ram_budget_bytes);
    EXPECT_LE(st.upload_peak_bytes,
              std::max<uint64_t>(po.upload_budget_bytes, BrickPool::SlotBytes(src.store())));
    if (st.complete_since >= 0 && *frames >= 2) break;
    src.cache().WaitIdle(5.0);
  }
  return image;
}

struct Diff {
  int max = 0;
  double mean = 0;
  double coverage = 0;  // of the reference: share of pixels with alpha > 0
};

Diff Compare(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  Diff d;
  EXPECT_EQ(a.size(), b.size());
  if (a.size() != b.size() || a.empty()) return d;
  double sum = 0;
  size_t covered = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const int e = std::abs(int(a[i]) - int(b[i]));
    d.max = std::max(d.max, e);
    sum += e;
    if (i % 4 == 3 && b[i] > 0) ++covered;
  }
  d.mean = sum / double(a.size());
  d.coverage = double(covered) / double(a.size() / 4);
  return d;
}

PagedVolumeOptions RoomyOptions() {
  PagedVolumeOptions po;
  po.ram_budget_bytes = size_t(8) << 20;
  po.gpu_budget_bytes = size_t(4) << 20;
  po.pixel_error = 0.5;  // level 0 everywhere at this size
  return po;
}

// The texture rendering of v and the paged rendering of its store (written
// as `name`) once nothing visible is missing, at most 40 frames.
struct BothRenderings {
  std::vector<uint8_t> want, got;
  PagedVolumeStats stats;
  int frames = 0;
};
BothRenderings RenderBoth(const Volume& v, const std::string& name, const PagedVolumeOptions& po) {
  BothRenderings b;
  const std::string path = WriteStore(v, name);
  std::unique_ptr<VolumeRenderer> ref = TextureRenderer(v);
  if (ref == nullptr) return b;
  b.want = Render(*ref);
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  if (!r.ok()) {
    ADD_FAILURE() << r.status().ToString();
    return b;
  }
  b.got = RenderUntilComplete(**r, *src, 40, &b.frames, po);
  b.stats = src->stats();
  return b;
}

TEST(RenderPaged, FullyResidentMatchesTheTextureSource) {
  const BothRenderings b = RenderBoth(BallVolume(96), "ball", RoomyOptions());
  const PagedVolumeStats& st = b.stats;
  const int frames = b.frames;
  EXPECT_GE(st.complete_since, 0) << st.Summary();
  const Diff d = Compare(b.got, b.want);
  std::printf("paged vs texture: max %d, mean %.4f per channel, coverage %.3f, %d frames\n", d.max,
              d.mean, d.coverage, frames);
  EXPECT_GT(d.coverage, 0.2);
  EXPECT_LE(d.max, 2) << "after " << frames << " frames; " << st.Summary();
  EXPECT_LT(d.mean, 0.1);
}

// Issue 16 item 10: the atlas was sampled as SHADER_READ_ONLY_OPTIMAL (its
// descriptor) while in GENERAL, one validation error per frame, and every
// brick copy drew a performance warning. Under the Khronos layer (ctest sets
// CVBAR_VK_VALIDATION=strict; run by hand, this test asks for it) streaming a
// store over several frames must report no error.
TEST(RenderPaged, StreamingUnderTheValidationLayerReportsNoError) {
  setenv("CVBAR_VK_VALIDATION", "strict", /*overwrite=*/0);
  Result<VulkanInstance> instance = VulkanInstanceBuilder().Build();
  ASSERT_TRUE(instance.ok()) << instance.status().ToString();
  ASSERT_TRUE(instance->validation_enabled());
  const uint64_t before = VulkanInstance::validation_errors();
  const std::string path = WriteStore(BallVolume(64), "ball_validate");
  Result<std::unique_ptr<BrickStore>> store = BrickStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  PagedVolumeOptions po = RoomyOptions();
  po.upload_budget_bytes = BrickPool::SlotBytes(**store);  // one brick a frame: many copies
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  int frames = 0;
  RenderUntilComplete(**r, *src, 12, &frames, po);
  EXPECT_GT(src->stats().uploaded_bricks_total, 4u) << src->stats().Summary();
  EXPECT_EQ(VulkanInstance::validation_errors(), before) << "see the [error vulkan] lines";
}

TEST(RenderPaged, SixteenBitStoreMatchesTheTextureSource) {
  Volume v = BallVolume(64);
  v.voxels16.resize(v.voxel_count());
  for (size_t i = 0; i < v.voxel_count(); ++i)
    v.voxels16[i] = uint16_t(v.voxels[i] * 257 + (i * 2654435761u >> 24) % 200);
  const BothRenderings b = RenderBoth(v, "ball16", RoomyOptions());
  Result<std::unique_ptr<BrickStore>> opened = BrickStore::Open(WriteStore(v, "ball16"));
  ASSERT_TRUE(opened.ok());
  ASSERT_EQ((*opened)->voxel_type(), BrickVoxelType::kU16);
  const Diff d = Compare(b.got, b.want);
  EXPECT_GT(d.coverage, 0.05);  // 64^3: a smaller box
  EXPECT_LE(d.max, 2);
  EXPECT_LT(d.mean, 0.1);
}

TEST(RenderPaged, SharpEdgesAcrossBrickBordersShowNoSeams) {
  const BothRenderings b = RenderBoth(StripeVolume(96), "stripes", RoomyOptions());
  const std::vector<uint8_t>& got = b.got;
  const std::vector<uint8_t>& want = b.want;
  ASSERT_EQ(got.size(), want.size());
  ASSERT_FALSE(got.empty());
  // The middle row crosses every stripe (a brick border at each edge).
  const int y = kH / 2;
  int row_max = 0;
  for (int x = 0; x < kW * 4; ++x) {
    const size_t i = size_t(y) * kW * 4 + x;
    row_max = std::max(row_max, std::abs(int(got[i]) - int(want[i])));
  }
  EXPECT_LE(row_max, 2);
  EXPECT_LE(Compare(got, want).max, 2);
}

TEST(RenderPaged, SmallPoolDrawsCoarseLevelsAndRecordsMisses) {
  const Volume v = BallVolume(96);
  const std::string path = WriteStore(v, "ball_small");
  Result<std::unique_ptr<BrickStore>> store = BrickStore::Open(path);
  ASSERT_TRUE(store.ok());
  PagedVolumeOptions po = RoomyOptions();
  // The coarsest level and 4 more slots; the rays keep asking for level 0.
  po.gpu_budget_bytes = BrickPool::FixedBytes(**store) + 5 * BrickPool::SlotBytes(**store);
  po.fit_budget = false;
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const std::vector<uint8_t> first = Render(**r);
  Render(**r);  // reads the first frame's misses
  // Drawn from the coarsest level: about the full image's coverage.
  std::unique_ptr<VolumeRenderer> ref = TextureRenderer(v);
  ASSERT_NE(ref, nullptr);
  const double full = Compare(Render(*ref), Render(*ref)).coverage;
  EXPECT_GT(Compare(first, first).coverage, 0.8 * full);
  EXPECT_GT(src->stats().misses_last, 0u);
  for (int f = 0; f < 6; ++f) {
    src->cache().WaitIdle(5.0);
    Render(**r);
    EXPECT_LE(src->stats().gpu_bricks, 5u);
    EXPECT_LE(src->stats().gpu_bytes, po.gpu_budget_bytes);
  }
  EXPECT_GT(src->stats().uploaded_bricks_total, 0u);
}

// The same small pool with the budget fitted: the scheduler settles on a
// pixel error whose bricks fit, so the view completes (nothing it wants is
// missing) instead of trading bricks forever, and the rays follow it.
TEST(RenderPaged, SmallPoolSettlesAtTheLevelItCanHold) {
  const Volume v = BallVolume(96);
  const std::string path = WriteStore(v, "ball_fit");
  Result<std::unique_ptr<BrickStore>> store = BrickStore::Open(path);
  ASSERT_TRUE(store.ok());
  PagedVolumeOptions po = RoomyOptions();
  po.gpu_budget_bytes = BrickPool::FixedBytes(**store) + 9 * BrickPool::SlotBytes(**store);
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  int frames = 0;
  RenderUntilComplete(**r, *src, 40, &frames, po);
  const PagedVolumeStats st = src->stats();
  EXPECT_GE(st.complete_since, 0) << st.Summary();
  EXPECT_GT(st.pixel_error, po.pixel_error) << st.Summary();
  EXPECT_LE(st.requested, st.gpu_slots) << st.Summary();
  // Held still, it stays complete: no brick it draws is evicted.
  const uint64_t uploaded = st.uploaded_bricks_total;
  for (int f = 0; f < 5; ++f) Render(**r);
  EXPECT_EQ(src->stats().misses_last, 0u) << src->stats().Summary();
  EXPECT_EQ(src->stats().uploaded_bricks_total, uploaded) << src->stats().Summary();
}

TEST(RenderPaged, OneBrickAFrameConvergesToTheFullImage) {
  const Volume v = BallVolume(96);
  const std::string path = WriteStore(v, "ball_slow");
  std::unique_ptr<VolumeRenderer> ref = TextureRenderer(v);
  ASSERT_NE(ref, nullptr);
  const std::vector<uint8_t> want = Render(*ref);
  PagedVolumeOptions po = RoomyOptions();
  po.upload_budget_bytes = 8192;  // one 18^3 brick a frame
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const std::vector<uint8_t> first = Render(**r);
  src->cache().WaitIdle(5.0);
  Render(**r);
  EXPECT_GT(src->stats().misses_last, 0u);
  EXPECT_GT(Compare(first, want).max, 2);  // coarse at first
  int frames = 0;
  const std::vector<uint8_t> got = RenderUntilComplete(**r, *src, 400, &frames, po);
  EXPECT_GE(src->stats().complete_since, 0) << src->stats().Summary();
  EXPECT_EQ(src->stats().misses_last, 0u);
  EXPECT_LE(Compare(got, want).max, 2) << "after " << frames << " frames";
  EXPECT_LE(src->stats().upload_peak_bytes, 8192u);
}

TEST(RenderPaged, BudgetBelowTheCoarsestLevelIsRefusedWithTheNumber) {
  const std::string path = WriteStore(BallVolume(96), "ball_budget");
  PagedVolumeOptions po = RoomyOptions();
  po.gpu_budget_bytes = 1024;
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(r.status().message().find("--gpu-budget: 1.0 KiB is smaller than the coarsest level ("),
            std::string::npos)
      << r.status().message();
  EXPECT_NE(r.status().message().find("KiB needed)"), std::string::npos) << r.status().message();
}

TEST(RenderPaged, CorruptBrickIsReportedAndItsCoarserLevelDrawn) {
  const std::string path = WriteStore(BallVolume(96), "ball_corrupt");
  // Flip a payload byte of level-0 brick (2, 2, 2): the middle of the ball.
  uint64_t offset = 0;
  {
    Result<std::unique_ptr<BrickStore>> s = BrickStore::Open(path);
    ASSERT_TRUE(s.ok());
    const BrickEntry* e = (*s)->Info(0, 2, 2, 2);
    ASSERT_NE(e, nullptr);
    ASSERT_GT(e->compressed_bytes, 0u);
    offset = e->offset + e->compressed_bytes / 2;
  }
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(std::streamoff(offset));
    char c = 0;
    f.read(&c, 1);
    c = char(c ^ 0x5a);
    f.seekp(std::streamoff(offset));
    f.write(&c, 1);
  }
  PagedVolumeSource* src = nullptr;
  const PagedVolumeOptions po = RoomyOptions();
  Result<std::unique_ptr<VolumeRenderer>> r = PagedRenderer(path, po, &src);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  std::vector<Status> failures;
  std::vector<uint8_t> image;
  for (int f = 0; f < 30; ++f) {
    image = Render(**r);
    for (Status& s : src->TakeFailures()) failures.push_back(s);
    src->cache().WaitIdle(5.0);
  }
  ASSERT_EQ(failures.size(), 1u);
  EXPECT_NE(failures[0].message().find("brick (level 0, 2, 2, 2)"), std::string::npos)
      << failures[0].message();
  const BrickId id = BrickId(src->store().Info(0, 2, 2, 2) - &src->store().entry(0));
  EXPECT_EQ(src->pool().entry(id), kPageFailed);
  EXPECT_GT(Compare(image, image).coverage, 0.2);  // still drawn
  EXPECT_EQ(src->stats().misses_last, 0u);         // the failed brick is not missed forever
}

TEST(RenderPaged, SlicesRefuseABrickStore) {
  const std::string path = WriteStore(BallVolume(32), "ball_slices");
  Result<std::unique_ptr<BrickStore>> opened = BrickStore::Open(path);
  ASSERT_TRUE(opened.ok());
  std::shared_ptr<const BrickStore> store(std::move(opened).value());
  RendererOptions opt = Options();
  opt.method = DvrMethod::kSlices;
  Result<std::unique_ptr<VolumeRenderer>> r = VolumeRenderer::Create(
      opt,
      [&](const VulkanDevice& device) -> Result<std::unique_ptr<VolumeSource>> {
        CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PagedVolumeSource> p,
                               PagedVolumeSource::Create(device, store, RoomyOptions()));
        return std::unique_ptr<VolumeSource>(std::move(p));
      },
      Ramp());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("--method slices"), std::string::npos);
}

// Colin27 (ch2better) from its brick store against the texture rendering
// of the same file: exact (no black/white classification: max 2/255), and
// with cvbar-brick's defaults (1 % black bricks are skipped, so faint voxels
// in them go: the mean stays tiny; measured max 44/255 on a few pixels).
void ExpectColin27(bool classify) {
  const char* kPath = "/usr/share/mricron/templates/ch2better.nii.gz";
  if (!std::filesystem::exists(kPath)) GTEST_FAIL() << kPath << " missing";
  Result<Volume> v = LoadVolume(kPath);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  Result<Look> look = ChooseLook(*v);
  ASSERT_TRUE(look.ok());
  const std::string path = ::testing::TempDir() + "/colin27.cvbs";
  BrickWriterOptions wo;
  wo.brick_edge = 32;
  if (!classify) {
    wo.black = 0;
    wo.white = 1;
  }
  ASSERT_TRUE(WriteBrickStore(*MakeVolumeSource(*v), path, wo).ok());
  RendererOptions opt;
  opt.width_px = 256;
  opt.height_px = 192;
  StereoRigOptions rig;
  rig.canvas = CanvasGeometry::Centered(0.4, 0.3);
  rig.width_px = opt.width_px;
  rig.height_px = opt.height_px;
  StereoFrame frame;
  ASSERT_TRUE(
      UpdateStereoFrame(rig, {0.03, 0.02, 0.6}, Eigen::Quaterniond::Identity(), &frame).ok());
  SceneState scene;
  Result<std::unique_ptr<VolumeRenderer>> ref = VolumeRenderer::Create(opt, *v, look->tf);
  ASSERT_TRUE(ref.ok()) << ref.status().ToString();
  CaptureSink want;
  ASSERT_TRUE((*ref)->RenderFrame(frame, scene, &want).ok());

  Result<std::unique_ptr<BrickStore>> opened = BrickStore::Open(path);
  ASSERT_TRUE(opened.ok());
  std::shared_ptr<const BrickStore> store(std::move(opened).value());
  PagedVolumeOptions po;
  po.ram_budget_bytes = size_t(64) << 20;
  po.gpu_budget_bytes = size_t(64) << 20;
  po.pixel_error = 0.5;
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = VolumeRenderer::Create(
      opt,
      [&](const VulkanDevice& device) -> Result<std::unique_ptr<VolumeSource>> {
        CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PagedVolumeSource> p,
                               PagedVolumeSource::Create(device, store, po));
        src = p.get();
        return std::unique_ptr<VolumeSource>(std::move(p));
      },
      look->tf);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  CaptureSink got;
  int f = 0;
  for (; f < 30; ++f) {
    ASSERT_TRUE((*r)->RenderFrame(frame, scene, &got).ok());
    if (src->stats().complete_since >= 0 && f >= 2) break;
    src->cache().WaitIdle(10.0);
  }
  EXPECT_GE(src->stats().complete_since, 0) << src->stats().Summary();
  for (int e = 0; e < 2; ++e) {
    const Diff d = Compare(got.images[e], want.images[e]);
    std::printf("colin27 (%s) eye %d: max %d, mean %.4f, coverage %.3f after %d frames\n",
                classify ? "1% black" : "exact", e, d.max, d.mean, d.coverage, f + 1);
    EXPECT_GT(d.coverage, 0.1);
    if (!classify) {
      EXPECT_LE(d.max, 2);
    }
    EXPECT_LT(d.mean, classify ? 0.05 : 0.01);
  }
}

TEST(RenderPaged, Colin27FromAnExactStoreMatchesTheTextureRendering) { ExpectColin27(false); }
TEST(RenderPaged, Colin27WithBlackBricksStaysCloseToTheTextureRendering) { ExpectColin27(true); }

TEST(RenderPagedApp, BudgetAndHoldOptionsAreChecked) {
  const char* ok[] = {"cvbar-render", "--head-path",     "orbit", "--hold-after",
                      "10",           "--gpu-budget",    "64",    "--ram-budget",
                      "128",          "--upload-budget", "8"};
  Result<RenderAppOptions> o = ParseRenderAppArgs(11, ok);
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->hold_after, 10);
  EXPECT_EQ(o->gpu_budget_mib, 64);
  EXPECT_EQ(o->ram_budget_mib, 128);
  EXPECT_EQ(o->upload_budget_mib, 8);
  const char* no_orbit[] = {"cvbar-render", "--head", "0,0,0.6", "--hold-after", "3"};
  Result<RenderAppOptions> bad = ParseRenderAppArgs(5, no_orbit);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("--hold-after"), std::string::npos);
  const char* zero[] = {"cvbar-render", "--gpu-budget", "0"};
  Result<RenderAppOptions> z = ParseRenderAppArgs(3, zero);
  ASSERT_FALSE(z.ok());
  EXPECT_NE(z.status().message().find("--gpu-budget"), std::string::npos);
}

using cvbar::testing_util::TempDir;

struct AppRun {
  int rc = 0;
  std::string out, err;  // err without the log lines ("[0.000 info ...")
};
AppRun RunApp(std::vector<const char*> args) {
  args.insert(args.begin(), "cvbar-render");
  AppRun run;
  Result<RenderAppOptions> o = ParseRenderAppArgs(int(args.size()), args.data());
  if (!o.ok()) {
    run.rc = 2;
    run.err = o.status().ToString();
    return run;
  }
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  run.rc = RunRenderApp(*o);
  run.out = ::testing::internal::GetCapturedStdout();
  std::istringstream err(::testing::internal::GetCapturedStderr());
  for (std::string line; std::getline(err, line);)
    if (line.rfind("[", 0) != 0) run.err += line + "\n";
  return run;
}

// Colin27 (ch2) as an exact store, for the app's runs.
std::string WriteColinStore(const std::string& path) {
  Result<Volume> v = LoadVolume(kDefaultVolumePath);
  EXPECT_TRUE(v.ok()) << v.status().ToString();
  if (!v.ok()) return path;
  BrickWriterOptions wo;
  wo.brick_edge = 32;
  wo.black = 0;
  wo.white = 1;
  EXPECT_TRUE(WriteBrickStore(*MakeVolumeSource(*v), path, wo).ok());
  return path;
}

// The still-picture rule: `--frames 1 --sink png` from a store wrote the
// coarsest level (bricks still streaming); now it waits for the complete
// view and matches the texture rendering of the same volume (measured max
// 2/255 as in Colin27FromAnExactStoreMatchesTheTextureRendering).
TEST(RenderPagedApp, StillPngFromAStoreWaitsForTheCompleteView) {
  if (!std::filesystem::exists(kDefaultVolumePath))
    GTEST_FAIL() << kDefaultVolumePath << " missing";
  TempDir dir;
  const std::string store = WriteColinStore(dir.File("ch2.cvbs"));
  const std::string want_dir = dir.File("texture"), got_dir = dir.File("paged");
  const std::vector<const char*> common = {
      "--head", "0.03,0.02,0.6", "--frames", "1",      "--width",
      "256",    "--height",      "192",      "--sink", "png"};
  auto with = [&](std::vector<const char*> extra) {
    std::vector<const char*> a = common;
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  const AppRun want = RunApp(with({"--volume", kDefaultVolumePath, "--out", want_dir.c_str()}));
  ASSERT_EQ(want.rc, 0) << want.err;
  const AppRun got =
      RunApp(with({"--volume", store.c_str(), "--pixel-error", "0.5", "--out", got_dir.c_str()}));
  ASSERT_EQ(got.rc, 0) << got.err;
  EXPECT_NE(got.out.find("render: still frames: 1 written after "), std::string::npos) << got.out;
  EXPECT_NE(got.out.find(" renderings (complete)"), std::string::npos) << got.out;
  EXPECT_EQ(got.err.find("not complete"), std::string::npos) << got.err;
  for (const char* eye : {"left", "right"}) {
    const std::string name = std::string("frame_0000_") + eye + ".png";
    const cv::Mat a = cv::imread(want_dir + "/" + name, cv::IMREAD_COLOR);
    const cv::Mat b = cv::imread(got_dir + "/" + name, cv::IMREAD_COLOR);
    ASSERT_FALSE(a.empty()) << name;
    ASSERT_FALSE(b.empty()) << name;
    ASSERT_EQ(a.size(), b.size());
    cv::Mat diff;
    cv::absdiff(a, b, diff);
    double max_diff = 0;
    cv::minMaxLoc(diff.reshape(1), nullptr, &max_diff);
    const double mean_diff = cv::mean(diff.reshape(1))[0];
    size_t lit = 0;
    for (auto p = a.begin<cv::Vec3b>(); p != a.end<cv::Vec3b>(); ++p)
      lit += ((*p)[0] | (*p)[1] | (*p)[2]) != 0;
    const double covered = double(lit) / double(a.total());
    std::printf("still %s: max %.0f, mean %.4f per channel, texture coverage %.3f\n", eye, max_diff,
                mean_diff, covered);
    EXPECT_GT(covered, 0.1);
    EXPECT_LE(max_diff, 4) << name;
    EXPECT_LT(mean_diff, 0.02) << name;
  }
}

// Live sinks never wait, and the timeout writes what there is, saying so.
TEST(RenderPagedApp, LiveSinksNeverWaitAndTheTimeoutSaysSo) {
  if (!std::filesystem::exists(kDefaultVolumePath))
    GTEST_FAIL() << kDefaultVolumePath << " missing";
  TempDir dir;
  const std::string store = WriteColinStore(dir.File("ch2.cvbs"));
  const AppRun live = RunApp({"--volume", store.c_str(), "--head", "0,0,0.6", "--frames", "1",
                              "--width", "64", "--height", "48", "--sink", "null"});
  ASSERT_EQ(live.rc, 0) << live.err;
  EXPECT_NE(live.out.find("render: 1 stereo frames, "), std::string::npos) << live.out;
  EXPECT_EQ(live.out.find("still frames"), std::string::npos) << live.out;
  // A moving head (the orbit) never waits either, whatever the sink.
  const std::string orbit_dir = dir.File("orbit");
  const AppRun orbit = RunApp({"--volume", store.c_str(), "--head-path", "orbit", "--frames", "1",
                               "--width", "64", "--height", "48", "--out", orbit_dir.c_str()});
  ASSERT_EQ(orbit.rc, 0) << orbit.err;
  EXPECT_NE(orbit.out.find("render: 1 stereo frames, "), std::string::npos) << orbit.out;
  // The first rendering can never count as complete (it needs the one
  // before it), so a timeout this short always hits.
  const std::string raw = dir.File("frames.raw");
  const AppRun hurried = RunApp({"--volume", store.c_str(), "--head", "0,0,0.6", "--frames", "1",
                                 "--width", "64", "--height", "48", "--sink", "raw", "--out",
                                 raw.c_str(), "--complete-timeout", "0.001"});
  ASSERT_EQ(hurried.rc, 0) << hurried.err;
  EXPECT_NE(hurried.err.find("cvbar-render: frame 0: view not complete after --complete-timeout "
                             "0.0 s"),
            std::string::npos)
      << hurried.err;
  EXPECT_NE(hurried.out.find("(1 not complete at the timeout)"), std::string::npos) << hurried.out;
  EXPECT_EQ(std::filesystem::file_size(raw), 2 * (RawSink::kHeaderBytes + 64 * 48 * 4));
  // What counts as a sink that keeps its frames: files, not a device or pipe.
  EXPECT_TRUE(RawSink::Create(raw).value()->keeps_frames());
  EXPECT_FALSE(RawSink::Create("/dev/null").value()->keeps_frames());
  EXPECT_TRUE(PngSink::Create(dir.File("png")).value()->keeps_frames());
  EXPECT_FALSE(NullSink().keeps_frames());
  const AppRun bad = RunApp({"--complete-timeout", "-1"});
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("--complete-timeout"), std::string::npos) << bad.err;
}

TEST(RenderPagedApp, StoresAreRecognisedByExtensionOrMagic) {
  const std::string path = WriteStore(BallVolume(32), "ball_magic");
  EXPECT_TRUE(IsBrickStorePath(path));
  const std::string renamed = ::testing::TempDir() + "/ball_magic.bin";
  std::filesystem::copy_file(path, renamed, std::filesystem::copy_options::overwrite_existing);
  EXPECT_TRUE(IsBrickStorePath(renamed));
  EXPECT_FALSE(IsBrickStorePath("/usr/share/mricron/templates/ch2better.nii.gz"));
  // The look level is the full volume here (it fits), the same voxels.
  Result<std::unique_ptr<BrickStore>> s = BrickStore::Open(path);
  ASSERT_TRUE(s.ok());
  Result<Volume> level0 = ReadLookLevel(**s);
  ASSERT_TRUE(level0.ok());
  EXPECT_EQ(level0->voxels, BallVolume(32).voxels);
}

}  // namespace
}  // namespace cvbar
