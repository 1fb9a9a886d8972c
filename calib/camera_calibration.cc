#include "calib/camera_calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/calibration_files.h"
#include "server/base/file_util.h"

namespace cvbar {
namespace {

struct Fit {
  cv::Mat K, D;
  double rms = 0;
  std::vector<double> per_view;
};

Fit Calibrate(const std::vector<const BoardObservation*>& views, cv::Size size,
              const CameraCalibrationOptions& o) {
  std::vector<std::vector<cv::Point3f>> objects;
  std::vector<std::vector<cv::Point2f>> images;
  for (const BoardObservation* v : views) {
    objects.push_back(ObjectPointsOf(o.board, *v));
    images.push_back(v->corners);
  }
  Fit f;
  f.K = cv::Mat::eye(3, 3, CV_64F);
  f.D = cv::Mat::zeros(1, o.model == DistortionModel::kRational8 ? 8 : 5, CV_64F);
  std::vector<cv::Mat> rvecs, tvecs;
  const int flags = o.model == DistortionModel::kRational8 ? cv::CALIB_RATIONAL_MODEL : 0;
  f.rms = cv::calibrateCamera(
      objects, images, size, f.K, f.D, rvecs, tvecs, flags,
      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
  // OpenCV may hand back a column or a longer vector: keep 1 x n.
  const int n = o.model == DistortionModel::kRational8 ? 8 : 5;
  f.D = f.D.reshape(1, 1).colRange(0, std::min(n, static_cast<int>(f.D.total()))).clone();
  for (size_t v = 0; v < views.size(); ++v) {
    std::vector<cv::Point2f> projected;
    cv::projectPoints(objects[v], rvecs[v], tvecs[v], f.K, f.D, projected);
    double sum = 0;
    for (size_t k = 0; k < projected.size(); ++k) {
      const cv::Point2f d = projected[k] - images[v][k];
      sum += d.dot(d);
    }
    f.per_view.push_back(std::sqrt(sum / projected.size()));
  }
  return f;
}

Status CheckWritten(const std::string& path) { return LoadCameraCalibration(path).status(); }

}  // namespace

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::vector<size_t> OutlierViews(const std::vector<double>& rms, double floor_px, int min_views,
                                 double* limit) {
  *limit = std::max(floor_px, 3 * Median(rms));
  std::vector<size_t> outliers;
  for (size_t v = 0; v < rms.size(); ++v)
    if (rms[v] > *limit) outliers.push_back(v);
  std::sort(outliers.begin(), outliers.end(), [&](size_t a, size_t b) { return rms[a] > rms[b]; });
  const size_t spare = rms.size() > static_cast<size_t>(min_views) ? rms.size() - min_views : 0;
  outliers.resize(std::min(outliers.size(), spare));
  return outliers;
}

Status ParseDistortionModel(const std::string& text, DistortionModel* out) {
  if (text == "5") {
    *out = DistortionModel::kFive;
  } else if (text == "rational8") {
    *out = DistortionModel::kRational8;
  } else {
    return InvalidArgument("'" + text + "' is not 5 or rational8");
  }
  return OkStatus();
}

Status CameraCalibrationOptions::Check() const {
  CVBAR_RETURN_IF_ERROR(board.Check());
  if (!(max_view_error_px > 0 && max_view_error_px <= 1000))
    return InvalidArgument("--max-view-error: must be in (0, 1000] px");
  if (min_views < 3) return InvalidArgument("min_views: must be >= 3");
  return OkStatus();
}

Status CameraCalibrationOptions::CheckInput() const {
  const int inputs = !images.empty() + !video.empty() + !device.empty() + !recording.empty();
  if (inputs != 1)
    return InvalidArgument("give exactly one of --images, --video, --device, --recording (" +
                           std::to_string(inputs) + " given)");
  if (!camera.empty() && recording.empty())
    return InvalidArgument("--camera: only with --recording");
  if (every < 1) return InvalidArgument("--every: must be >= 1");
  if (views < 1 || views > 1000) return InvalidArgument("--views: must be in [1, 1000]");
  return OkStatus();
}

namespace {

// The views of whichever input the options name (CheckInput passed).
Result<std::vector<BoardObservation>> LoadViews(const CameraCalibrationOptions& o, cv::Size* size) {
  if (!o.video.empty()) {
    VideoViewOptions v;
    v.every = o.every;
    return DetectBoardVideo(o.video, v, o.board, size);
  }
  if (!o.device.empty()) {
    LiveViewOptions l;
    l.views = o.views;
    return DetectBoardDevice(o.device, l, o.board, size, [](const std::string& line) {
      std::fprintf(stderr, "cvbar-calib: kept %s\n", line.c_str());
    });
  }
  if (!o.recording.empty()) return DetectBoardRecording(o.recording, o.camera, o.board, size);
  Result<std::vector<std::string>> files = GlobImages("images", o.images);
  if (!files.ok()) return files.status();
  return DetectBoardImages(*files, o.board, size);
}

}  // namespace

Result<CameraCalibration> CalibrateCameraViews(const std::vector<BoardObservation>& views,
                                               cv::Size image_size,
                                               const CameraCalibrationOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  std::vector<const BoardObservation*> kept;
  CameraCalibration c;
  for (const BoardObservation& v : views) {
    if (ViewUsable(o.board, v)) {
      kept.push_back(&v);
    } else {
      c.rejected.push_back({v.name, "no " + o.board.Text() + " board found"});
    }
  }
  if (kept.size() < static_cast<size_t>(o.min_views))
    return FailedPrecondition("too few views: " + std::to_string(kept.size()) + " with a " +
                              o.board.Text() + " board, need " + std::to_string(o.min_views));
  Fit fit;
  try {
    for (int round = 0;; ++round) {
      fit = Calibrate(kept, image_size, o);
      double limit;
      const std::vector<size_t> outliers =
          OutlierViews(fit.per_view, o.max_view_error_px, o.min_views, &limit);
      if (outliers.empty() || round == kMaxRejectionRounds) break;
      for (size_t v : outliers) {
        char reason[96];
        std::snprintf(reason, sizeof reason, "view RMS %.2f px > %.2f px", fit.per_view[v], limit);
        c.rejected.push_back({kept[v]->name, reason});
      }
      kept = WithoutIndices(kept, outliers);
    }
  } catch (const cv::Exception& e) {
    return Internal(std::string("calibrateCamera failed: ") + e.what());
  }
  c.image_size = image_size;
  c.camera_matrix = fit.K;
  c.distortion_coefficients = fit.D;
  c.rms = fit.rms;
  c.per_view_rms = fit.per_view;
  for (const BoardObservation* v : kept) {
    c.views.push_back(v->name);
    c.corners.push_back(v->corners);
  }
  return c;
}

Result<CameraCalibration> RunCameraCalibration(const CameraCalibrationOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  CVBAR_RETURN_IF_ERROR(o.CheckInput());
  cv::Size size;
  Result<std::vector<BoardObservation>> detected = LoadViews(o, &size);
  if (!detected.ok()) return detected.status();
  const std::vector<BoardObservation>& views = *detected;
  std::string first_without;
  for (const BoardObservation& v : views)
    if (v.corners.empty() && first_without.empty()) first_without = v.name;
  const size_t with_board =
      std::count_if(views.begin(), views.end(), [](const auto& v) { return !v.corners.empty(); });
  if (with_board < static_cast<size_t>(o.min_views))
    return FailedPrecondition(
        "too few views: " + std::to_string(with_board) + " of " + std::to_string(views.size()) +
        (o.images.empty() ? " views" : " images") + " show a " + o.board.Text() + " board" +
        (first_without.empty() ? "" : " (none in " + first_without + ")") + ", need " +
        std::to_string(o.min_views));
  Result<CameraCalibration> c = CalibrateCameraViews(views, size, o);
  if (!c.ok()) return c.status();
  // The report first: if it cannot be written, no calibration file is left
  // behind either (each file is atomic on its own, the pair is not).
  if (!o.report.empty()) CVBAR_RETURN_IF_ERROR(WriteCalibrationReport(*c, o.report));
  if (!o.out.empty()) CVBAR_RETURN_IF_ERROR(WriteCameraCalibration(*c, o.out));
  return c;
}

Status WriteCameraCalibration(const CameraCalibration& c, const std::string& path) {
  std::string yaml;
  try {
    cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
    fs << "camera_matrix" << c.camera_matrix;
    fs << "distortion_coefficients" << c.distortion_coefficients;
    fs << "image_width" << c.image_size.width;
    fs << "image_height" << c.image_size.height;
    fs << "rms" << c.rms;
    fs << "per_view_rms" << cv::Mat(c.per_view_rms, true).reshape(1, 1);
    fs << "views"
       << "[";
    for (const std::string& v : c.views) fs << v;
    fs << "]";
    yaml = fs.releaseAndGetString();
  } catch (const cv::Exception& e) {
    return Internal(path + ": cannot format the YAML: " + e.what());
  }
  return WriteFileAtomic(path, yaml, CheckWritten);
}

Status WritePngAtomic(const cv::Mat& image, const std::string& path) {
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return Internal(path + ": cannot encode the PNG");
  } catch (const cv::Exception& e) {
    return Internal(path + ": cannot encode the PNG: " + e.what());
  }
  return WriteFileAtomic(path,
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

Status WriteCalibrationReport(const CameraCalibration& c, const std::string& path) {
  return WritePngAtomic(DrawCalibrationReport(c), path);
}

cv::Mat DrawCalibrationReport(const CameraCalibration& c) {
  // Top: the image area, every kept corner as a dot (one hue per view) and
  // each board's outline; bottom: one bar per view, its RMS in px.
  const int w = std::max(c.image_size.width, 320), h = c.image_size.height, bars = 160;
  cv::Mat img(h + bars, w, CV_8UC3, cv::Scalar(24, 24, 24));
  const size_t n = c.views.size();
  double max_rms = 1e-9;
  for (double r : c.per_view_rms) max_rms = std::max(max_rms, r);
  for (size_t v = 0; v < n; ++v) {
    cv::Mat hsv(1, 1, CV_8UC3,
                cv::Scalar(static_cast<int>(180 * v / std::max<size_t>(n, 1)), 200, 255));
    cv::Mat bgr;
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    const cv::Vec3b col = bgr.at<cv::Vec3b>(0, 0);
    const cv::Scalar colour(col[0], col[1], col[2]);
    for (const cv::Point2f& p : c.corners[v]) cv::circle(img, p, 2, colour, -1, cv::LINE_AA);
    const int bw = std::max(1, (w - 20) / static_cast<int>(std::max<size_t>(n, 1)));
    const int bh = static_cast<int>((bars - 30) * c.per_view_rms[v] / max_rms);
    cv::rectangle(img, cv::Point(10 + v * bw, h + bars - 10 - bh),
                  cv::Point(10 + (v + 1) * bw - 2, h + bars - 10), colour, -1);
  }
  char text[128];
  std::snprintf(text, sizeof text, "%zu views, RMS %.3f px, worst view %.3f px, %zu rejected", n,
                c.rms, max_rms, c.rejected.size());
  cv::putText(img, text, cv::Point(10, h + 18), cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  return img;
}

}  // namespace cvbar
