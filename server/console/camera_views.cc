// Drawing and encoding the console's camera views (camera_views.h).
#include "server/console/camera_views.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace cvbar {

namespace {

constexpr double kDim = 0.35;  // the image under a mask, so the mask stands out

// A saturated BGR colour at the middle of a colour box's hue range (the
// range wraps through 0 when hue_min > hue_max).
cv::Scalar DisplayColour(const MarkerColour& c) {
  double hue = 0.5 * (c.hue_min + c.hue_max);
  if (c.hue_min > c.hue_max) hue = std::fmod(0.5 * (c.hue_min + c.hue_max + 180.0), 180.0);
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 255, 255)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b p = bgr.at<cv::Vec3b>(0, 0);
  return cv::Scalar(p[0], p[1], p[2]);
}

cv::Mat Dimmed(const cv::Mat& bgr) {
  cv::Mat out;
  bgr.convertTo(out, CV_8UC3, kDim);
  return out;
}

void DrawBlobs(const std::vector<Blob>& blobs, const std::vector<MarkerColour>& colours,
               cv::Mat* img) {
  for (size_t i = 0; i < blobs.size(); ++i) {
    const Blob& b = blobs[i];
    const cv::Scalar colour = b.marker >= 0 && b.marker < static_cast<int>(colours.size())
                                  ? DisplayColour(colours[b.marker])
                                  : cv::Scalar(255, 255, 255);
    const cv::Point c(static_cast<int>(std::lround(b.centroid.x())),
                      static_cast<int>(std::lround(b.centroid.y())));
    const int r = std::max(4, static_cast<int>(std::lround(std::sqrt(b.area / CV_PI))) + 3);
    cv::circle(*img, c, r, cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
    cv::circle(*img, c, r, colour, 1, cv::LINE_AA);
    cv::drawMarker(*img, c, colour, cv::MARKER_CROSS, 6, 1);
    cv::putText(*img, std::to_string(i), c + cv::Point(r + 2, -r), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
}

}  // namespace

const char* ViewKindName(ViewSpec::Kind kind) {
  switch (kind) {
    case ViewSpec::Kind::kImage:
      return "image";
    case ViewSpec::Kind::kMotion:
      return "motion";
    case ViewSpec::Kind::kColour:
      return "colour";
    case ViewSpec::Kind::kPreview:
      return "preview";
  }
  return "?";
}

std::string ViewSpec::Key(const std::vector<MarkerColour>& colours) const {
  std::string k = std::to_string(camera) + "/" + ViewKindName(kind);
  if (kind == Kind::kColour) k += ":" + (colour < 0 ? std::string("all") : colours[colour].name);
  if (kind == Kind::kPreview) {
    char buf[96];
    std::snprintf(buf, sizeof buf, ":%.1f,%.1f,%.1f,%.1f", box.hue_min, box.hue_max, box.sat_min,
                  box.val_min);
    k += buf;
  }
  return blobs ? k + "/b" : k;
}

Result<ViewSpec> ParseViewSpec(const JsonValue& item, const std::string& where,
                               const std::vector<MarkerColour>& colours, int cameras) {
  auto named = [&where](const Status& s) { return InvalidArgument(where + "." + s.message()); };
  if (!item.is_object()) return InvalidArgument(where + ": must be an object");
  ViewSpec spec;
  Result<int> camera = item.GetInt("camera", 0, cameras - 1);
  if (!camera.ok()) return named(camera.status());
  spec.camera = *camera;
  Result<std::string> view = item.GetStringOr("view", 16, "image");
  if (!view.ok()) return named(view.status());
  if (*view == "image")
    spec.kind = ViewSpec::Kind::kImage;
  else if (*view == "motion")
    spec.kind = ViewSpec::Kind::kMotion;
  else if (*view == "colour")
    spec.kind = ViewSpec::Kind::kColour;
  else if (*view == "preview")
    spec.kind = ViewSpec::Kind::kPreview;
  else
    return InvalidArgument(where + ".view: must be image, motion, colour or preview, not '" +
                           *view + "'");
  Result<bool> blobs = item.GetBoolOr("blobs", false);
  if (!blobs.ok()) return named(blobs.status());
  spec.blobs = *blobs;
  if (spec.kind == ViewSpec::Kind::kColour) {
    Result<std::string> colour = item.GetStringOr("colour", 64, "all");
    if (!colour.ok()) return named(colour.status());
    if (*colour != "all") {
      std::string known;
      for (size_t k = 0; k < colours.size(); ++k) {
        if (colours[k].name == *colour) spec.colour = static_cast<int>(k);
        known += (k ? ", " : "") + colours[k].name;
      }
      if (spec.colour < 0)
        return InvalidArgument(where + ".colour: no colour class '" + *colour + "' (" + known +
                               ")");
    }
  }
  if (spec.kind == ViewSpec::Kind::kPreview) {
    const JsonValue* box = item.Find("box");
    if (box == nullptr || !box->is_object())
      return InvalidArgument(where + ".box: a preview needs the box being taught");
    CVBAR_ASSIGN_OR_RETURN(spec.box, ParseColourBox(*box, where + ".box"));
    spec.box.name = "preview";
  }
  return spec;
}

Result<MarkerColour> ParseColourBox(const JsonValue& box, const std::string& where) {
  if (!box.is_object()) return InvalidArgument(where + ": must be an object");
  MarkerColour c;
  struct Field {
    const char* key;
    double max;
    double* out;
  };
  for (const Field& f : {Field{"hue_min", 180, &c.hue_min}, Field{"hue_max", 180, &c.hue_max},
                         Field{"sat_min", 255, &c.sat_min}, Field{"val_min", 255, &c.val_min}}) {
    Result<double> v = box.GetNumber(f.key, 0, f.max);
    if (!v.ok()) return InvalidArgument(where + "." + v.status().message());
    *f.out = *v;
  }
  return c;
}

cv::Mat ColourMask(const CameraSample& sample, const MarkerColour& colour) {
  ColourFilter filter(ColourFilterOptions{}, {colour});
  filter.SetGains(sample.gains);
  cv::Mat labels(sample.image.size(), CV_8UC1, cv::Scalar(0));
  filter.Classify(sample.image, {cv::Rect(0, 0, sample.image.cols, sample.image.rows)}, &labels);
  return labels * 255;
}

cv::Mat DrawCameraView(const CameraSample& sample, const ViewSpec& spec,
                       const std::vector<MarkerColour>& colours) {
  cv::Mat out;
  switch (spec.kind) {
    case ViewSpec::Kind::kImage:
      out = sample.image.clone();
      break;
    case ViewSpec::Kind::kMotion: {
      out = Dimmed(sample.image);
      if (!sample.motion_mask.empty()) {
        cv::Mat mask;
        cv::resize(sample.motion_mask, mask, sample.image.size(), 0, 0, cv::INTER_NEAREST);
        out.setTo(cv::Scalar(255, 255, 255), mask);
      }
      break;
    }
    case ViewSpec::Kind::kColour: {
      out = Dimmed(sample.image);
      for (size_t k = 0; k < colours.size(); ++k) {
        if (spec.colour >= 0 && spec.colour != static_cast<int>(k)) continue;
        out.setTo(DisplayColour(colours[k]), ColourMask(sample, colours[k]));
      }
      break;
    }
    case ViewSpec::Kind::kPreview:
      out = Dimmed(sample.image);
      out.setTo(cv::Scalar(255, 255, 255), ColourMask(sample, spec.box));
      break;
  }
  if (spec.blobs) DrawBlobs(sample.blobs, colours, &out);
  return out;
}

std::string EncodeJpeg(const cv::Mat& bgr, int quality) {
  if (bgr.empty()) return {};
  std::vector<uint8_t> bytes;
  cv::imencode(".jpg", bgr, bytes, {cv::IMWRITE_JPEG_QUALITY, std::clamp(quality, 1, 100)});
  return std::string(bytes.begin(), bytes.end());
}

}  // namespace cvbar
