// The console's camera views on a real synthetic frame: the colour mask
// lights exactly the tracker's marker pixels, the preview of a fitted box
// covers the marker it was fitted on, the motion view shows the moving
// mask, blobs are drawn, and watch items are validated field by field.
#include "server/console/camera_views.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "server/sim/scenarios.h"
#include "server/sim/synthetic_rig.h"
#include "server/vision/camera_front_end.h"

namespace cvbar {
namespace {

class CameraViews : public ::testing::Test {
 protected:
  void SetUp() override {
    SyntheticRigOptions o;
    const Rig cams = MakeSyntheticCameras(o);
    SyntheticRig rig(o, SceneByName("default", cams).value());
    image_ = rig.Render(0.5, 30)[0];
    for (const char* c : {"red", "green", "blue"}) colours_.push_back(NamedMarkerColour(c).value());
    CameraFrontEnd fe(FrontEndOptions{}, colours_, image_.cols, image_.rows);
    sample_.image = image_;
    sample_.blobs = fe.Process(image_, {});
    sample_.gains = fe.gains();
    sample_.motion_mask = cv::Mat(image_.rows / 2, image_.cols / 2, CV_8UC1, cv::Scalar(0));
    sample_.motion_mask(cv::Rect(10, 10, 20, 20)).setTo(255);
  }
  cv::Mat image_;
  std::vector<MarkerColour> colours_;
  CameraSample sample_;
};

TEST_F(CameraViews, ColourMaskCoversTheBlobsOfItsColour) {
  ASSERT_EQ(sample_.blobs.size(), 3u) << "the default scene shows three head markers";
  for (const Blob& b : sample_.blobs) {
    const cv::Mat mask = ColourMask(sample_, colours_[b.marker]);
    const cv::Point c(static_cast<int>(b.centroid.x()), static_cast<int>(b.centroid.y()));
    EXPECT_EQ(mask.at<uint8_t>(c), 255) << colours_[b.marker].name;
    // About the blob's own area, not the whole picture.
    EXPECT_NEAR(cv::countNonZero(mask), b.area, 0.5 * b.area + 20) << colours_[b.marker].name;
  }
}

TEST_F(CameraViews, ViewsDrawWhatTheyShow) {
  ViewSpec spec;
  spec.kind = ViewSpec::Kind::kColour;
  const cv::Mat all = DrawCameraView(sample_, spec, colours_);
  ASSERT_EQ(all.size(), image_.size());
  const Blob& b = sample_.blobs[0];
  const cv::Point c(static_cast<int>(b.centroid.x()), static_cast<int>(b.centroid.y()));
  const cv::Vec3b lit = all.at<cv::Vec3b>(c);
  EXPECT_EQ(std::max({lit[0], lit[1], lit[2]}), 255) << "a marker pixel in its full colour";
  // Away from the markers the image is dimmed.
  const cv::Vec3b bg = all.at<cv::Vec3b>(5, 5), raw = image_.at<cv::Vec3b>(5, 5);
  EXPECT_LE(bg[1], raw[1] * 0.4 + 1);

  spec.kind = ViewSpec::Kind::kMotion;
  const cv::Mat motion = DrawCameraView(sample_, spec, colours_);
  EXPECT_EQ(motion.at<cv::Vec3b>(30, 30), cv::Vec3b(255, 255, 255)) << "mask (10..30)*2";
  EXPECT_NE(motion.at<cv::Vec3b>(100, 100), cv::Vec3b(255, 255, 255));

  // A box fitted on one marker lights that marker in the preview.
  cv::Rect rect(c.x - 2, c.y - 2, 5, 5);
  MarkerColour fit = FitMarkerColour(image_, rect, "preview", sample_.gains).value();
  spec.kind = ViewSpec::Kind::kPreview;
  spec.box = fit;
  const cv::Mat preview = DrawCameraView(sample_, spec, colours_);
  EXPECT_EQ(preview.at<cv::Vec3b>(c), cv::Vec3b(255, 255, 255));

  spec.kind = ViewSpec::Kind::kImage;
  spec.blobs = true;
  const cv::Mat with_blobs = DrawCameraView(sample_, spec, colours_);
  EXPECT_GT(cv::norm(with_blobs, image_, cv::NORM_L1), 0.0) << "circles and ids drawn";

  const std::string jpeg = EncodeJpeg(with_blobs, 80);
  const cv::Mat back =
      cv::imdecode(std::vector<uint8_t>(jpeg.begin(), jpeg.end()), cv::IMREAD_COLOR);
  EXPECT_EQ(back.size(), image_.size());
}

TEST_F(CameraViews, WatchItemsAreValidated) {
  auto parse = [&](const char* json) {
    return ParseViewSpec(ParseJson(json).value(), "views[0]", colours_, 2);
  };
  Result<ViewSpec> ok = parse(R"({"camera":1,"view":"colour","colour":"green","blobs":true})");
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_EQ(ok->colour, 1);
  EXPECT_EQ(ok->Key(colours_), "1/colour:green/b");
  EXPECT_EQ(parse(R"({"camera":2})").status().message(),
            "views[0].camera: must be an integer in [0, 1], not 2");
  EXPECT_EQ(parse(R"({"camera":0,"view":"x"})").status().message(),
            "views[0].view: must be image, motion, colour or preview, not 'x'");
  EXPECT_EQ(parse(R"({"camera":0,"view":"colour","colour":"pink"})").status().message(),
            "views[0].colour: no colour class 'pink' (red, green, blue)");
  EXPECT_EQ(parse(R"({"camera":0,"view":"preview"})").status().message(),
            "views[0].box: a preview needs the box being taught");
  EXPECT_EQ(
      parse(
          R"({"camera":0,"view":"preview","box":{"hue_min":0,"hue_max":200,"sat_min":1,"val_min":1}})")
          .status()
          .message(),
      "views[0].box.hue_max: must be a number in [0, 180], not 200");
}

}  // namespace
}  // namespace cvbar
