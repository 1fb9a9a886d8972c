// cvbar-render on brick stores, through the app: the budget and hold options,
// a still PNG that waits for the complete view, live sinks that never wait,
// and the --complete-timeout message (the rendering itself:
// render_paged_test.cc).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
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
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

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
    const Result<RgbaImage> a = ReadPng(want_dir + "/" + name);
    const Result<RgbaImage> b = ReadPng(got_dir + "/" + name);
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    const ImageTolerance tolerance = {
        .max_diff = 4, .mean = Below(0.02), .channels = ImageTolerance::Channels::kRgb};
    size_t lit = 0;
    for (size_t p = 0; p < a->rgba.size(); p += 4)
      lit += (a->rgba[p] | a->rgba[p + 1] | a->rgba[p + 2]) != 0;
    const double covered = double(lit) / double(a->rgba.size() / 4);
    if (a->width == b->width && a->height == b->height) {
      const ImageDiff d = DiffImages(b->View(), a->View(), tolerance);
      std::printf("still %s: max %d, mean %.4f per channel, texture coverage %.3f\n", eye, d.max,
                  d.mean, covered);
    }
    EXPECT_GT(covered, 0.1);
    EXPECT_TRUE(ImagesMatch(std::string("still_") + eye, b->View(), a->View(), tolerance)) << name;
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

}  // namespace
}  // namespace cvbar
