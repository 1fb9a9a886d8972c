// The renderer tests' image comparator (golden.h): the figures, the failure
// message and the PNGs it writes, and the golden files.
#include "tests/render/golden.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

namespace cvbar {
namespace {

std::string Figure(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

bool Excluded(const ImageTolerance& t, int x, int y) {
  return x >= t.exclude[0] && x < t.exclude[2] && y >= t.exclude[1] && y < t.exclude[3];
}

int ChannelCount(const ImageTolerance& t) {
  return t.channels == ImageTolerance::Channels::kRgb ? 3 : 4;
}

// |a - b| of the compared channels, scaled by `gain`, as an opaque RGB image
// (alpha differences show as grey).
RgbaImage DiffImage(const RgbaImageView& a, const RgbaImageView& b, const ImageTolerance& t,
                    int gain) {
  RgbaImage d{a.width, a.height, std::vector<uint8_t>(size_t(a.width) * a.height * 4, 0)};
  const int channels = ChannelCount(t);
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      uint8_t* q = &d.rgba[(size_t(y) * a.width + x) * 4];
      q[3] = 255;
      if (Excluded(t, x, y)) continue;
      const uint8_t* p = a.row(y) + 4 * x;
      const uint8_t* r = b.row(y) + 4 * x;
      const int alpha = channels == 4 ? std::abs(int(p[3]) - int(r[3])) : 0;
      for (int c = 0; c < 3; ++c)
        q[c] = uint8_t(std::min(255, gain * std::max(std::abs(int(p[c]) - int(r[c])), alpha)));
    }
  return d;
}

// The sizes agree and every bound holds, or the failure: the bounds broken,
// the figures, and where the images went (`golden`: the reference's file).
::testing::AssertionResult Judge(const std::string& name, const RgbaImageView& actual,
                                 const RgbaImageView& expected, const ImageTolerance& t,
                                 const std::string& golden) {
  std::ostringstream what;
  what << name << ": ";
  if (actual.width != expected.width || actual.height != expected.height) {
    what << actual.width << "x" << actual.height << " image, expected " << expected.width << "x"
         << expected.height << "; " << WriteFailureImages(name, actual, expected, t, golden);
    if (!golden.empty()) what << "; golden " << golden;
    return ::testing::AssertionFailure() << what.str();
  }
  const ImageDiff d = DiffImages(actual, expected, t);
  std::vector<std::string> broken;
  if (d.max > t.max_diff)
    broken.push_back("max |diff| " + std::to_string(d.max) +
                     " (limit <= " + std::to_string(t.max_diff) + ")");
  if (!t.mean.Holds(d.mean))
    broken.push_back("mean |diff| " + Figure(d.mean) + " (limit " + t.mean.Text() + ")");
  if (!t.p99.Holds(d.p99))
    broken.push_back("p99 |diff| " + Figure(d.p99) + " (limit " + t.p99.Text() + ")");
  if (!t.off_fraction.Holds(d.off_fraction))
    broken.push_back(Figure(100 * d.off_fraction) + "% of pixels off by > " +
                     std::to_string(t.off_level) + " (limit " +
                     Limit{100 * t.off_fraction.value, t.off_fraction.strict}.Text() + "%)");
  if (t.min_psnr_db > 0 && !(d.psnr_db >= t.min_psnr_db))
    broken.push_back("PSNR " + Figure(d.psnr_db) + " dB (limit >= " + Figure(t.min_psnr_db) +
                     " dB)");
  if (broken.empty()) return ::testing::AssertionSuccess();
  for (size_t i = 0; i < broken.size(); ++i) what << (i ? ", " : "") << broken[i];
  what << "; " << d.Summary()
       << (t.channels == ImageTolerance::Channels::kRgb ? " (RGB)" : " (RGBA)") << "; ";
  what << WriteFailureImages(name, actual, expected, t, golden);
  if (!golden.empty()) what << "; golden " << golden;
  return ::testing::AssertionFailure() << what.str();
}

}  // namespace

std::string Limit::Text() const { return (strict ? "< " : "<= ") + Figure(value); }

std::string ImageDiff::Summary() const {
  return "max " + std::to_string(max) + ", mean " + Figure(mean) + ", p99 " + Figure(p99) +
         ", PSNR " + (std::isinf(psnr_db) ? std::string("inf") : Figure(psnr_db)) + " dB over " +
         std::to_string(pixels) + " px";
}

ImageDiff DiffImages(const RgbaImageView& actual, const RgbaImageView& expected,
                     const ImageTolerance& t) {
  CVBAR_CHECK(actual.width == expected.width && actual.height == expected.height);
  const int channels = ChannelCount(t);
  std::array<uint64_t, 256> histogram{};
  uint64_t sum = 0, sum2 = 0;
  size_t off = 0;
  ImageDiff d;
  for (int y = 0; y < actual.height; ++y)
    for (int x = 0; x < actual.width; ++x) {
      if (Excluded(t, x, y)) continue;
      const uint8_t* a = actual.row(y) + 4 * x;
      const uint8_t* b = expected.row(y) + 4 * x;
      if (t.covered_alpha >= 0 && a[3] <= t.covered_alpha && b[3] <= t.covered_alpha) continue;
      ++d.pixels;
      int worst = 0;
      for (int c = 0; c < channels; ++c) {
        const int e = std::abs(int(a[c]) - int(b[c]));
        ++histogram[e];
        sum += e;
        sum2 += uint64_t(e) * e;
        worst = std::max(worst, e);
      }
      d.max = std::max(d.max, worst);
      off += worst > t.off_level;
    }
  const uint64_t n = uint64_t(d.pixels) * channels;
  if (n == 0) return d;
  d.mean = double(sum) / double(n);
  d.off_fraction = double(off) / double(d.pixels);
  if (sum2 > 0) d.psnr_db = 10 * std::log10(255.0 * 255.0 * double(n) / double(sum2));
  // The k-th smallest difference, k = floor(0.99 n) (at most n - 1).
  const uint64_t k = std::min<uint64_t>(n - 1, uint64_t(0.99 * double(n)));
  uint64_t seen = 0;
  for (int e = 0; e < 256; ++e) {
    seen += histogram[e];
    if (seen > k) {
      d.p99 = e;
      break;
    }
  }
  return d;
}

::testing::AssertionResult ImagesMatch(const std::string& name, const RgbaImageView& actual,
                                       const RgbaImageView& expected,
                                       const ImageTolerance& tolerance) {
  return Judge(name, actual, expected, tolerance, "");
}

::testing::AssertionResult FramesMatch(const std::string& name, const CaptureSink& actual,
                                       const CaptureSink& expected,
                                       const ImageTolerance& tolerance) {
  if (actual.images.size() != expected.images.size())
    return ::testing::AssertionFailure() << name << ": " << actual.images.size()
                                         << " viewports, expected " << expected.images.size();
  std::string failures;
  for (size_t v = 0; v < actual.images.size(); ++v) {
    const ::testing::AssertionResult one = ImagesMatch(
        name + "_v" + std::to_string(v), actual.View(int(v)), expected.View(int(v)), tolerance);
    if (!one) failures += (failures.empty() ? "" : "\n") + std::string(one.message());
  }
  if (failures.empty()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << failures;
}

::testing::AssertionResult MatchesGolden(const std::string& name, const RgbaImageView& actual,
                                         const ImageTolerance& tolerance) {
  const char* src = std::getenv("CVBAR_SOURCE_DIR");
  if (src == nullptr)
    return ::testing::AssertionFailure() << name << ": CVBAR_SOURCE_DIR unset (ctest sets it)";
  const std::string path = std::string(src) + "/tests/data/" + name + ".png";
  if (std::getenv("CVBAR_UPDATE_GOLDENS") != nullptr) {
    const Status s = WritePng(path, actual);
    if (!s.ok()) return ::testing::AssertionFailure() << s.ToString();
    return ::testing::AssertionSuccess() << "wrote " << path;
  }
  Result<RgbaImage> golden = ReadPng(path);
  if (!golden.ok()) return ::testing::AssertionFailure() << golden.status().ToString();
  ImageTolerance rgb = tolerance;
  rgb.channels = ImageTolerance::Channels::kRgb;
  return Judge(name, actual, golden->View(), rgb, path);
}

Result<RgbaImage> ReadPng(const std::string& path) {
  if (!std::filesystem::exists(path)) return NotFound(path + ": missing");
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (bgr.empty()) return DataLoss(path + ": not a PNG");
  RgbaImage image{bgr.cols, bgr.rows, std::vector<uint8_t>(size_t(bgr.cols) * bgr.rows * 4)};
  for (int y = 0; y < bgr.rows; ++y)
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b c = bgr.at<cv::Vec3b>(y, x);
      uint8_t* p = &image.rgba[(size_t(y) * bgr.cols + x) * 4];
      p[0] = c[2];
      p[1] = c[1];
      p[2] = c[0];
      p[3] = 255;
    }
  return image;
}

Status WritePng(const std::string& path, const RgbaImageView& image) {
  cv::Mat bgr(image.height, image.width, CV_8UC3);
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      const uint8_t* p = image.row(y) + 4 * x;
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(p[2], p[1], p[0]);
    }
  if (!cv::imwrite(path, bgr, {cv::IMWRITE_PNG_COMPRESSION, 9}))
    return Internal(path + ": cannot write the PNG");
  return OkStatus();
}

std::string WriteFailureImages(const std::string& name, const RgbaImageView& actual,
                               const RgbaImageView& expected, const ImageTolerance& t,
                               const std::string& golden) {
  const std::string dir = FailureImageDir();
  int max = 0;
  if (actual.width == expected.width && actual.height == expected.height)
    max = DiffImages(actual, expected, t).max;
  const int gain = std::max(1, 255 / std::max(1, max));
  std::vector<std::string> written, failed;
  auto write = [&](const std::string& suffix, const RgbaImageView& image) {
    const std::string path = dir + "/" + name + "_" + suffix + ".png";
    (WritePng(path, image).ok() ? written : failed).push_back(suffix);
  };
  write("actual", actual);
  if (golden.empty()) write("expected", expected);
  if (actual.width == expected.width && actual.height == expected.height)
    write("diff", DiffImage(actual, expected, t, gain).View());
  std::string files, out;
  for (size_t i = 0; i < written.size(); ++i) files += (i ? "," : "") + written[i];
  if (written.size() > 1) files = "{" + files + "}";
  if (!written.empty())
    out =
        "images in " + dir + "/" + name + "_" + files + ".png (diff x" + std::to_string(gain) + ")";
  if (!failed.empty())
    out += (out.empty() ? "" : "; ") + std::string("cannot write ") +
           std::to_string(failed.size()) + " image(s) to " + dir;
  return out;
}

std::string FailureImageDir() {
  const char* out = std::getenv("CVBAR_TEST_OUTPUT_DIR");
  std::string dir = out ? out : ::testing::TempDir();
  if (!dir.empty() && dir.back() == '/') dir.pop_back();
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  dir += "/golden";
  if (info != nullptr) dir += std::string("/") + info->test_suite_name() + "." + info->name();
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  return dir;
}

}  // namespace cvbar
