// Scene files the renderer app tests share: a canvas file of two 64x48
// projectors (cvbar-calib canvas's format) and a small raw volume, so a run
// of cvbar-render with --canvas and --volume needs nothing from outside.
//
//   WriteTestCanvas(dir.File("canvas.yml"));
//   const std::string volume = WriteTestVolume(dir.path());  // --raw-dims 16,16,16
#pragma once

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/core.hpp>
#include <string>

#include "calib/canvas_file.h"

namespace cvbar {

// A canvas file of two 64x48 projectors, each showing the rectangle
// [-0.2, 0.2] x [-0.15, 0.15] m as an affine grid (projector 1 shifted a little).
inline void WriteTestCanvas(const std::string& path) {
  CanvasCalibration c;
  c.x0 = -0.2;
  c.x1 = 0.2;
  c.y0 = -0.15;
  c.y1 = 0.15;
  c.pixels_per_metre = 100;
  for (int p = 0; p < 2; ++p) {
    ProjectorCalibration pc;
    pc.name = "p" + std::to_string(p);
    pc.width = 64;
    pc.height = 48;
    pc.canvas_to_projector = cv::Mat(30, 40, CV_32FC2, cv::Scalar(0, 0));
    pc.canvas_valid = cv::Mat(30, 40, CV_8U, cv::Scalar(0));
    pc.projector_to_canvas = cv::Mat(48, 64, CV_32FC2);
    pc.projector_valid = cv::Mat(48, 64, CV_8U, cv::Scalar(1));
    for (int v = 0; v < 48; ++v)
      for (int u = 0; u < 64; ++u)
        pc.projector_to_canvas.at<cv::Vec2f>(v, u) = cv::Vec2f(
            float(-0.2 + 0.4 * (u + 0.5) / 64 + 0.01 * p), float(0.15 - 0.3 * (v + 0.5) / 48));
    c.projectors.push_back(std::move(pc));
  }
  ASSERT_TRUE(WriteCanvasCalibration(c, path).ok());
}

// A 16^3 raw u8 volume: a bright cube in a dim box.
inline std::string WriteTestVolume(const std::string& dir) {
  std::string voxels(16 * 16 * 16, char(20));
  for (int k = 4; k < 12; ++k)
    for (int j = 4; j < 12; ++j)
      for (int i = 4; i < 12; ++i) voxels[i + 16 * (j + 16 * k)] = char(200);
  const std::string path = dir + "/cube.raw";
  std::ofstream(path, std::ios::binary) << voxels;
  return path;
}

}  // namespace cvbar
