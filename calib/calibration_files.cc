#include "calib/calibration_files.h"

#include "server/vision/camera.h"

namespace cvbar {
namespace {

cv::Mat ToMat(const Eigen::MatrixXd& m) {
  cv::Mat out(static_cast<int>(m.rows()), static_cast<int>(m.cols()), CV_64F);
  for (int i = 0; i < out.rows; ++i)
    for (int j = 0; j < out.cols; ++j) out.at<double>(i, j) = m(i, j);
  return out;
}

// A distortion vector as the writers keep it: 1 x n.
cv::Mat RowVector(const Eigen::VectorXd& v) { return ToMat(v.transpose()); }

std::string SizeText(cv::Size s) {
  return std::to_string(s.width) + "x" + std::to_string(s.height) + " px";
}

}  // namespace

Result<CameraCalibration> LoadCameraCalibration(const std::string& path) {
  Result<OpenCvCameraFile> f = LoadOpenCvCamera(path);
  if (!f.ok()) return f.status();
  CameraCalibration c;
  c.image_size = cv::Size(f->width, f->height);
  c.camera_matrix = ToMat(f->K);
  c.distortion_coefficients = RowVector(f->distortion);
  c.rms = f->rms;
  return c;
}

Result<StereoCalibration> LoadStereoCalibration(const std::string& path) {
  Result<OpenCvStereoFile> f = LoadOpenCvStereo(path);
  if (!f.ok()) return f.status();
  StereoCalibration c;
  c.image_size = cv::Size(f->width, f->height);
  c.K1 = ToMat(f->K1);
  c.D1 = RowVector(f->D1);
  c.K2 = ToMat(f->K2);
  c.D2 = RowVector(f->D2);
  c.R = ToMat(f->R);
  c.T = ToMat(f->T);
  c.E = ToMat(f->E);
  c.F = ToMat(f->F);
  c.rms = f->rms;
  return c;
}

Status CheckImageSize(const std::string& file, cv::Size file_size, const std::string& image,
                      cv::Size image_size) {
  if (file_size == image_size) return OkStatus();
  return InvalidArgument(file + ": " + SizeText(file_size) + ", but " + image + " is " +
                         SizeText(image_size));
}

}  // namespace cvbar
