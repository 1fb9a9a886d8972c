// Calibration boards: --board COLSxROWS | charuco:COLSxROWS --square METRES
// [--marker METRES --dictionary 4X4_50] [--detector sb|classic].
//
// Chessboard (default): COLSxROWS counts *inner corners*. sb (default):
// findChessboardCornersSB (OpenCV's sector-based detector, robust to blur and
// perspective); classic: findChessboardCorners with adaptive thresholds. Both
// are refined by cornerSubPix on the saddle, which brings corners to ~0.05 px
// on synthetic views (tests/sim/board_test.cc). The whole board must be seen;
// corners come back row by row, the order of BoardObjectPoints().
//
// ChArUco (charuco:COLSxROWS): COLSxROWS counts *squares* (OpenCV's
// squaresX x squaresY), so the board has (COLS-1) x (ROWS-1) inner corners,
// corner id = r * (COLS-1) + c at ((c+1) s, (r+1) s, 0) in the board frame
// (OpenCV's chessboardCorners). Its ArUco markers (marker_m wide, from the
// dictionary) name the squares, so a view that shows only part of the board
// still says which corners it holds: partial views count when they hold at
// least min_corners (default 6) corners. Markers by cv::aruco::detectMarkers,
// corners by interpolateCornersCharuco (local homographies + cornerSubPix).
//
// The board (BoardSpec, its fields, Check() and frame) is server/sim/board_spec.h,
// shared with the simulator that renders it; --dictionary names:
// ArucoDictionaryNames() there.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"
#include "server/sim/board_spec.h"

namespace cvbar {

// One view's detected corners.
struct BoardObservation {
  std::string name;  // file name or "video.mp4#frame 120", for messages
  std::vector<cv::Point2f> corners;
  // Empty: the whole board, corner i is board corner i (row by row, the
  // chessboard case). Else corner i is board corner ids[i] (ChArUco, partial).
  std::vector<int> ids;
};

// "9x6" -> chessboard, cols 9, rows 6 (each in [2, 100]); "charuco:7x5" ->
// ChArUco of 7x5 squares (each in [3, 100]).
Status ParseBoardSize(const std::string& text, BoardSpec* out);
// "sb" | "classic".
Status ParseDetector(const std::string& text, BoardDetectorKind* out);

// Every corner in the board frame (z = 0), metres, in id order
// (BoardSpec::Corners() as OpenCV's object points).
std::vector<cv::Point3f> BoardObjectPoints(const BoardSpec& board);
// The board-frame points of one observation's corners (ids or the whole
// board); what every calibration builds its object points from.
std::vector<cv::Point3f> ObjectPointsOf(const BoardSpec& board, const BoardObservation& view);
// True when the view can enter a calibration: the whole chessboard, or at
// least min_corners ChArUco corners with valid, distinct ids.
bool ViewUsable(const BoardSpec& board, const BoardObservation& view);
// The corners two views of the same board share, in a's order (ids-less
// views: all). For stereo pairs and near-duplicate tests.
void CommonCorners(const BoardObservation& a, const BoardObservation& b, std::vector<int>* ids,
                   std::vector<cv::Point2f>* in_a, std::vector<cv::Point2f>* in_b);

// The board in a CV_8UC1 or CV_8UC3 image. Chessboard: the whole board or
// kNotFound "<name>: no 9x6 board found"; ChArUco: the corners seen, or
// kNotFound "<name>: no charuco:7x5 board found (3 corners, need 6)".
Result<BoardObservation> DetectBoardView(const cv::Mat& image, const BoardSpec& board,
                                         const std::string& name);
// The whole board's corners in id order (a partial ChArUco view: kNotFound).
Result<std::vector<cv::Point2f>> DetectBoard(const cv::Mat& image, const BoardSpec& board,
                                             const std::string& name);

// The printable ChArUco board (CharucoBoard::draw): px_per_square pixels per
// square, a white margin of margin_px; board point (X, Y) is at texture
// coordinate (margin_px + X / s * px_per_square, same for Y), texel k
// covering [k, k + 1). kInvalidArgument for a chessboard or a bad size.
Result<cv::Mat> DrawCharucoBoard(const BoardSpec& board, int px_per_square, int margin_px);

// Puts detected corners in one order whatever the view: a mirrored grid (rows
// turning anticlockwise onto columns in the image) is unmirrored, then the
// grid is turned by 180 degrees when the square between the first four
// corners (the colour of the first corner's outside diagonal square) is
// lighter than its neighbour (sampled in the grey image). So the first
// corner is the one whose outside diagonal square is black, and every
// camera of a set reports a board's corners alike. DetectBoard applies it
// to chessboards; ChArUco corners carry their ids already.
void OrderBoardCorners(const cv::Mat& grey, const BoardSpec& board,
                       std::vector<cv::Point2f>* corners);

}  // namespace cvbar
