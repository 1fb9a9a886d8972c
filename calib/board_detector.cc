#include "calib/board_detector.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "server/base/cli.h"

namespace cvbar {

Status BoardOptions::Check() const {
  if (cols < 2 || cols > 100 || rows < 2 || rows > 100)
    return InvalidArgument("--board: inner corners must be in [2, 100] each");
  if (!(square_m > 0 && square_m <= 10)) return InvalidArgument("--square: must be in (0, 10] m");
  return OkStatus();
}

Status ParseBoardSize(const std::string& text, BoardOptions* out) {
  const size_t x = text.find('x');
  int cols = 0, rows = 0;
  if (x == std::string::npos || !cli::ParseValue(text.substr(0, x), &cols).ok() ||
      !cli::ParseValue(text.substr(x + 1), &rows).ok())
    return InvalidArgument("'" + text + "' is not COLSxROWS");
  if (cols < 2 || cols > 100 || rows < 2 || rows > 100)
    return InvalidArgument("'" + text + "': inner corners must be in [2, 100] each");
  out->cols = cols;
  out->rows = rows;
  return OkStatus();
}

Status ParseDetector(const std::string& text, BoardDetectorKind* out) {
  if (text == "sb") {
    *out = BoardDetectorKind::kSectorBased;
  } else if (text == "classic") {
    *out = BoardDetectorKind::kClassic;
  } else {
    return InvalidArgument("'" + text + "' is not sb or classic");
  }
  return OkStatus();
}

std::vector<cv::Point3f> BoardObjectPoints(const BoardOptions& board) {
  std::vector<cv::Point3f> out;
  for (int j = 0; j < board.rows; ++j)
    for (int i = 0; i < board.cols; ++i)
      out.emplace_back(static_cast<float>(i * board.square_m),
                       static_cast<float>(j * board.square_m), 0.0f);
  return out;
}

Result<std::vector<cv::Point2f>> DetectBoard(const cv::Mat& image, const BoardOptions& board,
                                             const std::string& name) {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (grey.type() != CV_8UC1) return InvalidArgument(name + ": not an 8-bit grey or colour image");
  const cv::Size size(board.cols, board.rows);
  std::vector<cv::Point2f> corners;
  bool found = false;
  try {
    if (board.detector == BoardDetectorKind::kSectorBased) {
      found = cv::findChessboardCornersSB(grey, size, corners, cv::CALIB_CB_ACCURACY);
    } else {
      found = cv::findChessboardCorners(
          grey, size, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    }
    if (found)
      cv::cornerSubPix(grey, corners, cv::Size(5, 5), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4));
  } catch (const cv::Exception& e) {
    return InvalidArgument(name + ": board detection failed: " + e.what());
  }
  if (!found || corners.size() != static_cast<size_t>(board.cols) * board.rows)
    return NotFound(name + ": no " + std::to_string(board.cols) + "x" + std::to_string(board.rows) +
                    " board found");
  return corners;
}

}  // namespace cvbar
