// Readers of the calibration files cvbar-calib writes (OpenCV FileStorage
// YAML, keys documented in camera_calibration.h and stereo_calibration.h),
// returning the structs the writers take, so a file read back is what was
// written. The key checks live in server/vision/camera.h (LoadOpenCvCamera,
// LoadOpenCvStereo: cvbar-trackd reads stereo.yml too); these convert.
//
// Every error is one line naming the file and the key:
//   "stereo.yml: K1: expected a 3x3 matrix, got 3x2"
//   "camera.yml: image_width: missing"
//   "camera.yml: 640x480 px, but board.png is 800x600 px"   (CheckImageSize)
//
//   Result<StereoCalibration> c = LoadStereoCalibration("stereo.yml");
//   if (!c.ok()) return c.status();
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "calib/camera_calibration.h"
#include "calib/stereo_calibration.h"
#include "server/base/status.h"

namespace cvbar {

// camera_matrix, distortion_coefficients, image_size and rms are filled
// (views and per-view errors are not read back).
Result<CameraCalibration> LoadCameraCalibration(const std::string& path);

// K1 D1 K2 D2 R T E F, image_size, rms; the per-pair fields stay empty.
Result<StereoCalibration> LoadStereoCalibration(const std::string& path);

// kInvalidArgument "<file>: WxH px, but <image> is WxH px" when a camera
// calibrated at file_size meets an image of another size.
Status CheckImageSize(const std::string& file, cv::Size file_size, const std::string& image,
                      cv::Size image_size);

}  // namespace cvbar
