// The exit lines of a cvbar-render run (client/render/run_report.h), from
// frame timings fed in by hand: no device, no volume.
#include "client/render/run_report.h"

#include <gtest/gtest.h>

#include <string>

namespace cvbar {
namespace {

constexpr int64_t kMs = 1000000;

// A 2-viewport 800x600 run on "llvmpipe" writing to out/.
RunReport BaseReport() {
  RunReport r;
  r.width_px = 800;
  r.height_px = 600;
  r.device_name = "llvmpipe";
  r.output = "out";
  return r;
}

TEST(RunReport, FixedSamplingGivesRatesAndMeansPerFrame) {
  RunReport r = BaseReport();
  r.frames = 4;
  // Four frames of 50 ms wall time, 40 ms of it on the GPU.
  for (int f = 0; f < 4; ++f) r.AddRendering(50 * kMs, 40 * kMs);
  r.seconds = 0.5;
  r.cpu_seconds = 0.2;
  r.coverage = 0.31;
  r.last_head = Eigen::Vector3d(0, 0, 0.6);
  EXPECT_EQ(FormatRunReport(r),
            "render: 4 stereo frames, 8.00 stereo frames/s, coverage 31.0%, volume 40.0 ms, "
            "readback 10.0 ms, cpu 0.050 s per stereo frame (800x600 per eye, device llvmpipe)\n"
            "render: fixed sampling, step 1.00 voxels\n"
            "render: last head position (0.000, 0.000, 0.600) m, output out\n");
}

TEST(RunReport, WarpSlicesAndStalePosesAddTheirParts) {
  RunReport r = BaseReport();
  r.step_voxels = 0.5;
  r.slices = true;
  r.slice_count = 321;
  r.warp = true;
  // The first frame's warp is left out by the loop: two of three measured.
  r.warp_ns = 3 * kMs / 2 + 1 * kMs / 2;
  r.warp_frames = 2;
  for (int f = 0; f < 3; ++f) r.AddRendering(100 * kMs, 90 * kMs);
  r.stale_frames = 2;
  r.seconds = 0.3;
  r.cpu_seconds = 0.9;
  r.output = "none (null sink)";
  EXPECT_EQ(FormatRunReport(r),
            "render: 3 stereo frames, 10.00 stereo frames/s, coverage 0.0%, volume 90.0 ms, "
            "warp 1.000 ms, readback 10.0 ms, cpu 0.300 s per stereo frame (800x600 per eye, "
            "device llvmpipe)\n"
            "render: method slices, 321 slices in the last left view (spacing 0.50 voxels)\n"
            "render: fixed sampling, step 0.50 voxels\n"
            "render: 2 frames with a stale pose\n"
            "render: last head position (0.000, 0.000, 0.000) m, output none (null sink)\n");
}

TEST(RunReport, AdaptiveSamplingListsTheFramesPerLevel) {
  RunReport r = BaseReport();
  r.target_fps = 20;
  r.frames = 12;
  for (int f = 0; f < 12; ++f) r.AddRendering(f < 2 ? 80 * kMs : 40 * kMs, 30 * kMs);
  r.frames_at_level = {2, 0, 0, 10, 0, 0, 0};
  r.last_step_voxels = 3;
  r.last_pixel_stride = 1;
  r.level_frames = 10;
  r.level_ns = 400 * kMs;
  r.seconds = 0.6;
  r.cpu_seconds = 1.2;
  const std::string text = FormatRunReport(r);
  EXPECT_NE(text.find("render: 12 stereo frames, 20.00 stereo frames/s, coverage 0.0%, volume "
                      "30.0 ms, readback 16.7 ms, cpu 0.100 s per stereo frame"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("render: adaptive sampling to 20.0 stereo frames/s: frames at step "
                      "(voxels)/pixels per ray: 2 at step 1.00/1px, 10 at step 3.00/1px; last "
                      "3.00/1px, held for its last 10 frames at 25.00 stereo frames/s\n"),
            std::string::npos)
      << text;
  EXPECT_EQ(text.find("fixed sampling"), std::string::npos) << text;
}

TEST(RunReport, StillPicturesAndBricksAfterTheHeadStopped) {
  RunReport r = BaseReport();
  r.frames = 2;
  r.still = true;
  for (int f = 0; f < 5; ++f) r.AddRendering(20 * kMs, 10 * kMs);
  r.still_wait_ns = 250 * kMs;
  r.still_timeouts = 1;
  r.seconds = 0.35;
  r.cpu_seconds = 0.5;
  r.hold_after = 0;
  PagedVolumeStats st;
  st.complete_since = 3;
  st.upload_mb_per_s = 812;
  r.bricks = st;
  r.brick_failures = {DataLoss("brick 7 of level 0: bad checksum")};
  r.peak_rss_mib = 123.3;
  const std::string text = FormatRunReport(r);
  EXPECT_NE(text.find("render: 5 stereo frames, 14.29 stereo frames/s,"), std::string::npos)
      << text;
  EXPECT_NE(text.find("render: still frames: 2 written after 5 renderings (1 not complete at the "
                      "timeout), 0.25 s waiting\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("render: brick 7 of level 0: bad checksum (its coarser level drawn)\n"
                      "render: bricks: " +
                      st.Summary() +
                      ", full resolution 3 frames after the head stopped, upload 812 MB/s, "
                      "peak RSS 123.3 MiB\n"),
            std::string::npos)
      << text;
  // Without a complete view: how many frames the head has stood still since.
  r.bricks->complete_since = -1;
  EXPECT_NE(FormatRunReport(r).find(", not at full resolution 1 frames after the head stopped"),
            std::string::npos);
}

}  // namespace
}  // namespace cvbar
