// Chessboard detection for calibration: --board COLSxROWS (inner corners)
// --square METRES [--detector sb|classic].
//
// sb (default): findChessboardCornersSB (OpenCV's sector-based detector,
// robust to blur and perspective); classic: findChessboardCorners with
// adaptive thresholds. Both are refined by cornerSubPix on the saddle, which
// brings corners to ~0.05 px on synthetic views (tests/sim/board_test.cc).
// Corners come back row by row, the order of BoardObjectPoints().
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

enum class BoardDetectorKind { kSectorBased, kClassic };

struct BoardOptions {
  int cols = 9, rows = 6;  // inner corners
  double square_m = 0.025;
  BoardDetectorKind detector = BoardDetectorKind::kSectorBased;
  // kInvalidArgument "--board: ..." / "--square: ...".
  Status Check() const;
};

// "9x6" -> cols 9, rows 6 (each in [2, 100]).
Status ParseBoardSize(const std::string& text, BoardOptions* out);
// "sb" | "classic".
Status ParseDetector(const std::string& text, BoardDetectorKind* out);

// The corners in the board frame (z = 0), metres, row by row.
std::vector<cv::Point3f> BoardObjectPoints(const BoardOptions& board);

// The inner corners of the board in a CV_8UC1 or CV_8UC3 image; kNotFound
// "<name>: no 9x6 board found" when the detector finds none.
Result<std::vector<cv::Point2f>> DetectBoard(const cv::Mat& image, const BoardOptions& board,
                                             const std::string& name);

}  // namespace cvbar
