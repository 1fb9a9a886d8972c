// The canvas calibration's report PNG: the usable area over the camera
// image, and per projector its map, its departure from a homography and its
// valid mask. The pieces are drawn by DrawCanvasUsable and
// DrawCanvasDisplacement, which the console's canvas desk serves too.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/canvas_calibration.h"
#include "calib/opencv_error.h"
#include "server/base/file_util.h"

namespace cvbar {

cv::Mat DrawCanvasUsable(const CanvasCalibration& c, const CameraModel& camera,
                         const cv::Mat& camera_image) {
  cv::Mat top;
  if (camera_image.empty())
    top = cv::Mat(camera.height, camera.width, CV_8UC3, cv::Scalar(24, 24, 24));
  else if (camera_image.channels() == 1)
    cv::cvtColor(camera_image, top, cv::COLOR_GRAY2BGR);
  else
    top = camera_image.clone();
  // The usable rectangle's outline, sampled so lens distortion bends it.
  std::vector<cv::Point> outline;
  const cv::Mat k = c.CornersInWorld();
  for (int e = 0; e < 4; ++e) {
    const int f = (e + 1) % 4;
    for (int s = 0; s < 32; ++s) {
      const double t = s / 32.0;
      const Eigen::Vector3d p((1 - t) * k.at<double>(e, 0) + t * k.at<double>(f, 0),
                              (1 - t) * k.at<double>(e, 1) + t * k.at<double>(f, 1), 0);
      Eigen::Vector2d px;
      if (camera.Project(p, &px))
        outline.emplace_back(static_cast<int>(px.x()), static_cast<int>(px.y()));
    }
  }
  if (!outline.empty()) cv::polylines(top, outline, true, cv::Scalar(0, 220, 0), 2, cv::LINE_AA);
  char text[160];
  std::snprintf(text, sizeof text, "usable %.3f x %.3f m, %.0f px/m, %zu projectors", c.width_m(),
                c.height_m(), c.pixels_per_metre, c.projectors.size());
  cv::putText(top, text, cv::Point(10, 24), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 220, 0), 1,
              cv::LINE_AA);
  return top;
}

// The displacement from the map's best-fit homography (what a flat canvas
// and ideal optics would give).
cv::Mat DrawCanvasDisplacement(const ProjectorCalibration& p, double* max_px) {
  const cv::Mat& m = p.canvas_to_projector;
  std::vector<cv::Point2f> from, to;
  const int stride = std::max(1, std::min(m.rows, m.cols) / 40);
  for (int r = 0; r < m.rows; r += stride)
    for (int col = 0; col < m.cols; col += stride) {
      const cv::Vec2f uv = m.at<cv::Vec2f>(r, col);
      if (!p.canvas_valid.at<uchar>(r, col) || std::isnan(uv[0])) continue;
      from.emplace_back(static_cast<float>(col), static_cast<float>(r));
      to.emplace_back(uv[0], uv[1]);
    }
  cv::Mat displacement(m.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  *max_px = 0;
  if (from.size() < 4) return displacement;
  const cv::Mat H = cv::findHomography(from, to, 0);
  if (H.empty()) return displacement;
  cv::Mat d(m.size(), CV_32FC2, cv::Scalar(0, 0));
  for (int r = 0; r < m.rows; ++r)
    for (int col = 0; col < m.cols; ++col) {
      const cv::Vec2f uv = m.at<cv::Vec2f>(r, col);
      if (!p.canvas_valid.at<uchar>(r, col) || std::isnan(uv[0])) continue;
      const cv::Mat x = H * (cv::Mat_<double>(3, 1) << col, r, 1);
      const double w = x.at<double>(2);
      const cv::Vec2f e(static_cast<float>(uv[0] - x.at<double>(0) / w),
                        static_cast<float>(uv[1] - x.at<double>(1) / w));
      d.at<cv::Vec2f>(r, col) = e;
      *max_px = std::max<double>(*max_px, std::hypot(e[0], e[1]));
    }
  for (int r = 0; r < m.rows; ++r)
    for (int col = 0; col < m.cols; ++col) {
      const cv::Vec2f e = d.at<cv::Vec2f>(r, col);
      const double len = std::hypot(e[0], e[1]);
      if (len == 0 || *max_px == 0) continue;
      const double hue = (std::atan2(e[1], e[0]) + M_PI) / (2 * M_PI) * 179;
      displacement.at<cv::Vec3b>(r, col) = cv::Vec3b(cv::saturate_cast<uchar>(hue), 255,
                                                     cv::saturate_cast<uchar>(255 * len / *max_px));
    }
  cv::cvtColor(displacement, displacement, cv::COLOR_HSV2BGR);
  return displacement;
}

Status WriteCanvasReport(const CanvasCalibration& c, const CameraModel& camera,
                         const cv::Mat& camera_image, const std::string& path) {
  const cv::Mat top = DrawCanvasUsable(c, camera, camera_image);
  // Below, per projector: its canvas -> projector map (u -> red, v ->
  // green), the displacement from the best-fit homography (hue: direction,
  // brightness: length, up to the printed maximum) and the valid mask
  // (invalid red).
  const int per = 3;
  const int tile_w = top.cols / static_cast<int>(per * std::max<size_t>(1, c.projectors.size()));
  std::vector<cv::Mat> tiles;
  for (const ProjectorCalibration& p : c.projectors) {
    const cv::Mat& m = p.canvas_to_projector;
    cv::Mat field(m.size(), CV_8UC3, cv::Scalar(0, 0, 0));
    for (int r = 0; r < m.rows; ++r)
      for (int col = 0; col < m.cols; ++col) {
        const cv::Vec2f uv = m.at<cv::Vec2f>(r, col);
        if (!p.canvas_valid.at<uchar>(r, col) || std::isnan(uv[0])) continue;
        field.at<cv::Vec3b>(r, col) =
            cv::Vec3b(64, cv::saturate_cast<uchar>(255.0 * uv[1] / p.height),
                      cv::saturate_cast<uchar>(255.0 * uv[0] / p.width));
      }
    double max_px = 0;
    const cv::Mat displacement = DrawCanvasDisplacement(p, &max_px);
    cv::Mat mask(m.size(), CV_8UC3, cv::Scalar(180, 180, 180));
    mask.setTo(cv::Scalar(0, 0, 200), p.canvas_valid == 0);
    char label[96];
    std::snprintf(label, sizeof label, " vs homography, max %.2f px", max_px);
    const std::string labels[per] = {p.name + " canvas->projector", p.name + label,
                                     p.name + " valid"};
    const cv::Mat* images[per] = {&field, &displacement, &mask};
    for (int k = 0; k < per; ++k) {
      cv::Mat t;
      const int h = std::max(1, m.rows * tile_w / std::max(1, m.cols));
      cv::resize(*images[k], t, cv::Size(tile_w, h), 0, 0, cv::INTER_AREA);
      cv::putText(t, labels[k], cv::Point(6, 16), cv::FONT_HERSHEY_SIMPLEX, 0.4,
                  cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
      tiles.push_back(t);
    }
  }
  int tiles_h = 0;
  for (const cv::Mat& t : tiles) tiles_h = std::max(tiles_h, t.rows);
  cv::Mat img(top.rows + tiles_h, top.cols, CV_8UC3, cv::Scalar(24, 24, 24));
  top.copyTo(img(cv::Rect(0, 0, top.cols, top.rows)));
  for (size_t i = 0; i < tiles.size(); ++i)
    tiles[i].copyTo(
        img(cv::Rect(static_cast<int>(i) * tile_w, top.rows, tiles[i].cols, tiles[i].rows)));
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", img, png)) return Internal(path + ": cannot encode the PNG");
  } catch (const cv::Exception& e) {
    return Internal(path + ": cannot encode the PNG: " + OpenCvErrorLine(e));
  }
  return WriteFileAtomic(path,
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace cvbar
