// The one image comparator of the renderer tests: a captured frame against a
// reference frame (another rendering, a CPU reference) or a golden PNG under
// tests/data/, within a stated tolerance.
//
// Every comparison measures the same figures over the compared channels
// (RGB or RGBA) of the compared pixels (all, or only those covered in
// either image): the largest |a - b|, its mean, its 99th percentile, the
// share of pixels with a channel more than `off_level` off, and the PSNR.
// The tolerance bounds some of them; each test keeps the bounds it had
// before this comparator existed, `AtMost` (<=) or `Below` (<) as it said.
//
// On failure the comparator writes <name>_actual.png, <name>_expected.png
// (frames only; a golden is its own file) and <name>_diff.png (|a - b| of the
// compared channels, scaled so the largest difference is white) into
// $CVBAR_TEST_OUTPUT_DIR or ::testing::TempDir(), under
// golden/<Suite>.<Test>/, and says all of it in one failure message:
//
//   EXPECT_TRUE(ImagesMatch("eye0", got.View(0), want.View(0), {.max_diff = 2}));
//   EXPECT_TRUE(MatchesGolden("look_ch2_left", image, kGoldenTolerance));
//
// Goldens: tests/data/<name>.png, RGB (alpha is not stored or compared).
// Approve new ones with CVBAR_UPDATE_GOLDENS=1 (CVBAR_SOURCE_DIR names the
// source tree; ctest sets it): the test writes the actual image as golden.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "client/render/output_sink.h"
#include "server/base/status.h"
#include "tests/render/capture_sink.h"

namespace cvbar {

// A bound on one measured figure: "at most x" (<=) or "below x" (<). The
// default bounds nothing.
struct Limit {
  double value = std::numeric_limits<double>::infinity();
  bool strict = false;
  bool Holds(double x) const { return strict ? x < value : x <= value; }
  std::string Text() const;  // "<= 3", "< 0.1"
};
inline Limit AtMost(double x) { return {x, false}; }
inline Limit Below(double x) { return {x, true}; }

// What a comparison checks. The default is exact: every RGBA channel of
// every pixel equal.
struct ImageTolerance {
  enum class Channels { kRgb, kRgba };
  int max_diff = 0;        // largest |a - b| of any compared channel, inclusive; 255: unbounded
  Limit mean{};            // mean |a - b| over the compared channels
  Limit p99{};             // 99th percentile of |a - b| over the compared channels
  int off_level = 255;     // with off_fraction: the share of compared pixels with
  Limit off_fraction{};    // a channel more than off_level off
  double min_psnr_db = 0;  // PSNR over the compared channels at least this; 0: unbounded
  Channels channels = Channels::kRgba;
  // >= 0: compare only pixels whose alpha exceeds this in either image.
  int covered_alpha = -1;
  // x0, y0, x1, y1 (pixels, x1 and y1 exclusive): a rectangle left out.
  std::array<int, 4> exclude = {0, 0, 0, 0};
};

// The figures of one comparison; `pixels` == 0 when nothing was compared.
struct ImageDiff {
  int max = 0;
  double mean = 0;
  double p99 = 0;
  double off_fraction = 0;
  double psnr_db = std::numeric_limits<double>::infinity();  // inf: identical
  size_t pixels = 0;
  std::string Summary() const;  // "max 3, mean 0.0012, p99 0, PSNR 62.1 dB over 15360 px"
};

// Measures actual against expected (same size; CHECKed).
ImageDiff DiffImages(const RgbaImageView& actual, const RgbaImageView& expected,
                     const ImageTolerance& tolerance);

// Passes when the sizes agree and every bound of `tolerance` holds;
// otherwise writes the PNGs described above and fails with one message
// naming `name`, each broken bound, the figures and the files.
::testing::AssertionResult ImagesMatch(const std::string& name, const RgbaImageView& actual,
                                       const RgbaImageView& expected,
                                       const ImageTolerance& tolerance);

// ImagesMatch for every viewport of two captured frames, named
// "<name>_v<viewport>"; fails when they hold different viewport counts.
::testing::AssertionResult FramesMatch(const std::string& name, const CaptureSink& actual,
                                       const CaptureSink& expected,
                                       const ImageTolerance& tolerance);

// The same against tests/data/<name>.png (RGB channels only, whatever
// tolerance.channels says); with CVBAR_UPDATE_GOLDENS set, writes it instead.
::testing::AssertionResult MatchesGolden(const std::string& name, const RgbaImageView& actual,
                                         const ImageTolerance& tolerance);

// An RGBA image that owns its pixels (rows of width * 4 bytes).
struct RgbaImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgba;
  RgbaImageView View() const { return {width, height, size_t(width) * 4, rgba.data()}; }
};

// A PNG file as RGBA (alpha 255 when the file has none); kNotFound or
// kDataLoss with the path when it is missing or not an image.
Result<RgbaImage> ReadPng(const std::string& path);

// Writes the RGB channels of `image` as a PNG; kInternal when it cannot.
Status WritePng(const std::string& path, const RgbaImageView& image);

// The folder a failing comparison of the running test writes into (made).
std::string FailureImageDir();

// Writes <name>_actual.png, <name>_expected.png (unless `golden` names the
// reference's file) and <name>_diff.png into FailureImageDir(), as a
// failing comparison does, for a test whose other checks on the pair
// failed; returns the sentence that says where ("images in ...").
std::string WriteFailureImages(const std::string& name, const RgbaImageView& actual,
                               const RgbaImageView& expected, const ImageTolerance& tolerance,
                               const std::string& golden = "");

}  // namespace cvbar
