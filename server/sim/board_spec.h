// A calibration board: what is printed (chessboard or ChArUco, its grid,
// square and marker sizes, marker dictionary, white margin) and how a view
// of it is read. One type for the simulator, which renders it
// (server/sim/board.h), and the calibration, which detects it
// (calib/board_detector.h) and binds it to --board, --square, --marker,
// --dictionary and --detector (calib/calib_cli.cc). It lives here, the lower
// of the two layers, because the simulator must not see the calibration.
//
// Chessboard (kind kChessboard): cols x rows *inner corners*. Board frame:
// origin at the first inner corner, x along a row (cols), y along a column
// (rows), z = 0 the printed plane, so inner corner (i, j) (index j * cols +
// i, OpenCV's order) is at (i * s, j * s, 0); the checker area spans
// (-s, -s)..(cols * s, rows * s).
//
// ChArUco (kind kCharuco): cols x rows *squares* (OpenCV's squaresX x
// squaresY), so (cols - 1) x (rows - 1) inner corners; corner id
// j * (cols - 1) + i is at ((i + 1) s, (j + 1) s, 0) (OpenCV's
// chessboardCorners) and the squares span (0, 0)..(cols * s, rows * s). An
// ArUco marker marker_m metres wide from `dictionary` sits in every white
// square.
//
// Either kind: a white margin of margin_squares squares surrounds the
// squares.
//
//   BoardSpec b;                       // the 9x6 chessboard of 25 mm squares
//   b.kind = BoardKind::kCharuco;      // or: ParseBoardSize("charuco:8x6", &b)
//   b.cols = 8, b.rows = 6, b.square_m = 0.06, b.marker_m = 0.04;
//   CVBAR_RETURN_IF_ERROR(b.Check());  // b.Text() == "charuco:8x6"
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

enum class BoardKind { kChessboard, kCharuco };
// How calib/board_detector.h finds a chessboard's corners: sb
// (findChessboardCornersSB) or classic (findChessboardCorners).
enum class BoardDetectorKind { kSectorBased, kClassic };

struct BoardSpec {
  BoardKind kind = BoardKind::kChessboard;
  int cols = 9, rows = 6;             // chessboard: inner corners; ChArUco: squares
  double square_m = 0.025;            // edge of one square, metres
  double margin_squares = 1.0;        // white border around the squares, squares
  double marker_m = 0;                // ChArUco marker edge, metres, < square_m
  std::string dictionary = "4X4_50";  // ChArUco: ArucoDictionaryNames()
  // How a view is read (the renderer ignores these).
  BoardDetectorKind detector = BoardDetectorKind::kSectorBased;  // chessboard only
  int min_corners = 6;  // ChArUco: fewer in a view: no board found

  // kInvalidArgument "--board: ..." / "--square: ..." / "margin_squares: ..."
  // / "--marker: ..." / "--dictionary: ..." / "min_corners: ...": cols and
  // rows in [2, 100] (ChArUco [3, 100]), square in (0, 10] m, margin in
  // [0, 10] squares; ChArUco: marker in (0, square), a known dictionary with
  // markers enough for cols * rows / 2 white squares, min_corners >= 4.
  Status Check() const;
  // The --board spelling: "9x6", "charuco:7x5".
  std::string Text() const;
  // Corners of the whole board: cols * rows, or (cols - 1) * (rows - 1).
  int CornerCount() const;
  // Inner corner (i, j) in the board frame, metres (see above).
  Eigen::Vector3d Corner(int i, int j) const {
    const int first = kind == BoardKind::kCharuco ? 1 : 0;
    return {(i + first) * square_m, (j + first) * square_m, 0.0};
  }
  // All inner corners, in id order (row by row, OpenCV's order).
  std::vector<Eigen::Vector3d> Corners() const;
};

// The dictionary names a ChArUco board accepts: "4X4_50", "4X4_100", ...,
// "7X7_1000", "ARUCO_ORIGINAL", in the order of OpenCV's
// cv::aruco::PREDEFINED_DICTIONARY_NAME (index i is OpenCV's dictionary i).
const std::vector<std::string>& ArucoDictionaryNames();
// Index of a dictionary in ArucoDictionaryNames(); -1 when unknown.
int ArucoDictionaryIndex(const std::string& name);
// Markers in dictionary `index` of ArucoDictionaryNames() (asserted valid).
int ArucoDictionaryMarkers(int index);

}  // namespace cvbar
