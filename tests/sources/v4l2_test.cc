// V4L2 without a camera: the pure helpers, and the failure paths of opening.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "server/sources/v4l2_source.h"

namespace cvbar {
namespace {

constexpr uint32_t kYuyv = V4L2_PIX_FMT_YUYV;
constexpr uint32_t kMjpeg = V4L2_PIX_FMT_MJPEG;

TEST(V4l2Formats, FourccNamesRoundTrip) {
  EXPECT_EQ(FourccFromName("YUYV"), kYuyv);
  EXPECT_EQ(FourccFromName("MJPEG"), kMjpeg);
  EXPECT_EQ(FourccFromName("MJPG"), kMjpeg);
  EXPECT_EQ(FourccFromName("H264"), 0u);
  EXPECT_EQ(FourccName(kYuyv), "YUYV");
  EXPECT_EQ(FourccName(kMjpeg), "MJPG");
}

TEST(V4l2Formats, ChooseFormatPrefersExactThenNearestThenTheOtherFourcc) {
  const std::vector<V4l2Format> offered = {{kYuyv, 1280, 720},
                                           {kYuyv, 640, 480},
                                           {kYuyv, 320, 240},
                                           {kMjpeg, 1920, 1080},
                                           {kMjpeg, 640, 480}};
  EXPECT_EQ(ChooseFormat(offered, {kYuyv, 640, 480}).value(), (V4l2Format{kYuyv, 640, 480}));
  EXPECT_EQ(ChooseFormat(offered, {kMjpeg, 1920, 1080}).value(), (V4l2Format{kMjpeg, 1920, 1080}));
  // Nearest size of the wanted fourcc: 800x600 -> 640x480 (area ratio 1.56 vs 1.92 for 720p).
  EXPECT_EQ(ChooseFormat(offered, {kYuyv, 800, 600}).value(), (V4l2Format{kYuyv, 640, 480}));
  EXPECT_EQ(ChooseFormat(offered, {kYuyv, 1280, 800}).value(), (V4l2Format{kYuyv, 1280, 720}));
  // Only MJPEG offered: falls back to it.
  const std::vector<V4l2Format> mjpeg_only = {{kMjpeg, 640, 480}};
  EXPECT_EQ(ChooseFormat(mjpeg_only, {kYuyv, 640, 480}).value(), (V4l2Format{kMjpeg, 640, 480}));
  const std::vector<V4l2Format> neither = {{V4L2_PIX_FMT_H264, 640, 480}};
  const Result<V4l2Format> bad = ChooseFormat(neither, {kYuyv, 640, 480});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(), "offers neither YUYV nor MJPEG (offers: H264 640x480)");
}

TEST(V4l2Convert, YuyvOfAKnownBuffer) {
  // 4x2 pixels: row 0 = grey, dark/bright pair, then a red-ish and a
  // blue-ish pair; row 1 repeats with the padding of a 12-byte stride.
  const int w = 4, h = 2, stride = 12;
  std::vector<uint8_t> buf(static_cast<size_t>(stride * h), 0xee);
  const uint8_t row[8] = {/*Y0*/ 128, /*U*/ 128, /*Y1*/ 128, /*V*/ 128,
                          /*Y0*/ 60,  /*U*/ 90,  /*Y1*/ 200, /*V*/ 240};
  for (int r = 0; r < h; ++r) std::copy(row, row + 8, buf.begin() + r * stride);
  cv::Mat bgr;
  ASSERT_TRUE(YuyvToBgr(buf.data(), buf.size(), w, h, stride, &bgr).ok());
  ASSERT_EQ(bgr.type(), CV_8UC3);
  ASSERT_EQ(bgr.cols, 4);
  ASSERT_EQ(bgr.rows, 2);
  for (int r = 0; r < h; ++r) {
    const cv::Vec3b grey = bgr.at<cv::Vec3b>(r, 0);
    EXPECT_EQ(grey[0], grey[1]);
    EXPECT_EQ(grey[1], grey[2]);
    EXPECT_NEAR(grey[0], 128, 2);
    EXPECT_EQ(bgr.at<cv::Vec3b>(r, 1), grey);  // Y1 of the same chroma pair
    const cv::Vec3b dark = bgr.at<cv::Vec3b>(r, 2), bright = bgr.at<cv::Vec3b>(r, 3);
    // V = 240 (strong red), U = 90 (less blue): red dominates both pixels.
    EXPECT_GT(dark[2], dark[0] + 40);
    EXPECT_GT(bright[2], bright[1] + 40);
    EXPECT_GT(bright[1], dark[1] + 100);  // luma differs by 140 within the pair
  }
  // Same picture from an unpadded buffer.
  std::vector<uint8_t> tight;
  for (int r = 0; r < h; ++r)
    for (int i = 0; i < 2 * w; ++i) tight.push_back(buf[static_cast<size_t>(r * stride + i)]);
  cv::Mat bgr2;
  ASSERT_TRUE(YuyvToBgr(tight.data(), tight.size(), w, h, 0, &bgr2).ok());
  EXPECT_EQ(cv::norm(bgr, bgr2, cv::NORM_INF), 0);
  // Too small for the frame.
  const Status st = YuyvToBgr(tight.data(), tight.size() - 1, w, h, 0, &bgr2);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(), "YUYV frame of 15 bytes, 4x2 needs 16");
}

TEST(V4l2Convert, YuyvMatchesOpenCvsRgbToYuvRoundTrip) {
  // A smooth colour image converted to YUYV by hand (BT.601 video range,
  // Y in [16, 235], as cameras send and OpenCV's YUV2BGR_YUYV expects) and
  // back stays within a few levels.
  cv::Mat src(8, 16, CV_8UC3);
  for (int r = 0; r < src.rows; ++r)
    for (int c = 0; c < src.cols; ++c)
      src.at<cv::Vec3b>(r, c) = cv::Vec3b(20 + 10 * c, 60 + 15 * r, 180);
  std::vector<uint8_t> yuyv;
  for (int r = 0; r < src.rows; ++r) {
    for (int c = 0; c < src.cols; c += 2) {
      double y[2], u = 0, v = 0;
      for (int k = 0; k < 2; ++k) {
        const cv::Vec3b p = src.at<cv::Vec3b>(r, c + k);
        const double B = p[0], G = p[1], R = p[2];
        y[k] = 16 + 0.257 * R + 0.504 * G + 0.098 * B;
        u += 0.5 * (128 - 0.148 * R - 0.291 * G + 0.439 * B);
        v += 0.5 * (128 + 0.439 * R - 0.368 * G - 0.071 * B);
      }
      for (double x : {y[0], u, y[1], v}) yuyv.push_back(cv::saturate_cast<uint8_t>(x));
    }
  }
  cv::Mat back;
  ASSERT_TRUE(YuyvToBgr(yuyv.data(), yuyv.size(), src.cols, src.rows, 0, &back).ok());
  cv::Mat diff;
  cv::absdiff(src, back, diff);
  double worst;
  cv::minMaxLoc(diff.reshape(1), nullptr, &worst);
  EXPECT_LE(worst, 12);  // chroma is shared by pixel pairs
}

// UVC cameras leave the Huffman tables out of their MJPEG frames.
std::vector<uint8_t> StripDht(const std::vector<uint8_t>& jpeg) {
  std::vector<uint8_t> out(jpeg.begin(), jpeg.begin() + 2);
  size_t i = 2;
  while (i + 4 <= jpeg.size()) {
    const uint8_t m = jpeg[i + 1];
    if (m == 0xda) break;
    const size_t len = (static_cast<size_t>(jpeg[i + 2]) << 8) | jpeg[i + 3];
    if (m != 0xc4)
      out.insert(out.end(), jpeg.begin() + static_cast<long>(i),
                 jpeg.begin() + static_cast<long>(i + 2 + len));
    i += 2 + len;
  }
  out.insert(out.end(), jpeg.begin() + static_cast<long>(i), jpeg.end());
  return out;
}

TEST(V4l2Convert, MjpegWithAndWithoutHuffmanTables) {
  cv::Mat src(48, 64, CV_8UC3);
  cv::randu(src, 0, 255);
  cv::GaussianBlur(src, src, cv::Size(0, 0), 2.0);
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", src, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90}));
  const cv::Mat reference = cv::imdecode(jpeg, cv::IMREAD_COLOR);
  cv::Mat out;
  ASSERT_TRUE(MjpegToBgr(jpeg.data(), jpeg.size(), 64, 48, &out).ok());
  EXPECT_EQ(cv::norm(out, reference, cv::NORM_INF), 0);

  const std::vector<uint8_t> bare = StripDht(jpeg);
  ASSERT_LT(bare.size(), jpeg.size());  // the tables really were removed
  const std::vector<uint8_t> fixed = WithDefaultHuffmanTables(bare.data(), bare.size());
  EXPECT_EQ(fixed.size(), bare.size() + 420);  // one DHT segment with the four standard tables
  cv::Mat out2;
  ASSERT_TRUE(MjpegToBgr(bare.data(), bare.size(), 64, 48, &out2).ok());
  EXPECT_EQ(cv::norm(out2, reference, cv::NORM_INF), 0);
  // A frame that has tables is left alone.
  EXPECT_EQ(WithDefaultHuffmanTables(jpeg.data(), jpeg.size()), jpeg);

  const Status wrong_size = MjpegToBgr(jpeg.data(), jpeg.size(), 640, 480, &out);
  EXPECT_EQ(wrong_size.code(), StatusCode::kDataLoss);
  const std::vector<uint8_t> garbage(100, 0x42);
  EXPECT_EQ(MjpegToBgr(garbage.data(), garbage.size(), 0, 0, &out).code(), StatusCode::kDataLoss);
}

TEST(V4l2Timestamps, MidExposureFromDriverStamps) {
  const timeval tv{12, 345678};
  const int64_t stamp = 12'345'678'000LL, dequeue = 99'000'000'000LL, exposure = 8'000'000;
  const uint32_t mono = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
  // End-of-frame stamp (the default): half an exposure earlier.
  EXPECT_EQ(MidExposureNs(tv, mono | V4L2_BUF_FLAG_TSTAMP_SRC_EOF, exposure, dequeue),
            stamp - exposure / 2);
  // Start-of-exposure stamp: half an exposure later.
  EXPECT_EQ(MidExposureNs(tv, mono | V4L2_BUF_FLAG_TSTAMP_SRC_SOE, exposure, dequeue),
            stamp + exposure / 2);
  // Unknown exposure: the stamp as it is.
  EXPECT_EQ(MidExposureNs(tv, mono, 0, dequeue), stamp);
  // Not a monotonic stamp: the dequeue time stands in for the end of frame.
  EXPECT_EQ(MidExposureNs(tv, V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN, 0, dequeue), dequeue);
  EXPECT_EQ(MidExposureNs(tv, V4L2_BUF_FLAG_TIMESTAMP_COPY, exposure, dequeue),
            dequeue - exposure / 2);
}

TEST(V4l2Camera, OpeningAMissingDeviceFailsWithOneClearLine) {
  V4l2Camera cam;
  V4l2Camera::Request req;
  req.device = "/dev/video-nonexistent";
  const Status st = cam.Open(req);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message(), "/dev/video-nonexistent: cannot open: No such file or directory");
  EXPECT_EQ(st.message().find('\n'), std::string::npos);
  EXPECT_FALSE(cam.is_open());
}

TEST(V4l2Camera, OpeningSomethingThatIsNotACameraFails) {
  V4l2Camera cam;
  V4l2Camera::Request req;
  req.device = "/dev/null";
  const Status st = cam.Open(req);
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition) << st.message();
  EXPECT_EQ(st.message(), "/dev/null: not a V4L2 device: Inappropriate ioctl for device");
  EXPECT_FALSE(cam.is_open());
}

TEST(V4l2Source, StartFailsNamingTheDevice) {
  SourceConfig c;
  c.kind = "v4l2";
  c.cameras = {{"left", "", "", "/dev/video-nonexistent"}};
  auto source = MakeFrameSource(c).value();
  const Status st = source->Start();
  EXPECT_EQ(st.ToString(),
            "NOT_FOUND: /dev/video-nonexistent: cannot open: No such file or directory");
  source->Stop();
  EXPECT_EQ(source->Next().status().code(), StatusCode::kFailedPrecondition);
}

TEST(V4l2Source, ConfigErrorsNameTheField) {
  SourceConfig c;
  c.kind = "v4l2";
  c.cameras = {{"", "", "", "/dev/video0"}, {"", "", "", ""}};
  EXPECT_EQ(c.Check().message(), "source.cameras[1].device: missing");
  c.cameras[1].device = "/dev/video1";
  c.v4l2.pixel_format = "H264";
  EXPECT_EQ(c.Check().message(), "source.v4l2.pixel_format: must be YUYV or MJPEG (got \"H264\")");
  c.v4l2.pixel_format = "MJPEG";
  c.v4l2.buffers = 1;
  EXPECT_EQ(c.Check().message(), "source.v4l2.buffers: must be in [2, 32] buffers, not 1");
  c.v4l2.buffers = 4;
  // The frame size is bounded before any buffer is sized from it.
  c.v4l2.width = 1 << 20;
  EXPECT_EQ(c.Check().message(), "source.v4l2.width: must be in [16, 4096] pixels, not 1048576");
  V4l2Source::Options o;
  o.devices = {"/dev/video0"};
  o.v4l2.height = -480;
  EXPECT_EQ(o.Check().message(), "source.v4l2.height: must be in [16, 4096] pixels, not -480");
  o.v4l2.height = 480;
  o.v4l2.frame_timeout_s = 1e-9;
  EXPECT_EQ(o.Check().message(),
            "source.v4l2.frame_timeout_s: must be in [0.01, 3600] s, not 1e-09");
}

}  // namespace
}  // namespace cvbar
