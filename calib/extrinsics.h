// `cvbar-calib extrinsics`: the seed's daily step. A rig's intrinsics (and,
// jointly, its cameras' relative poses) are kept; where the rig is in the
// canvas frame is re-estimated from one image per camera of a chessboard at
// a known place.
//
// Frames. The canvas frame is the tracker's world: origin at the canvas
// centre, x right, y up, z towards the viewer, metres. The board frame is
// OpenCV's (board_detector.h): origin at the first inner corner, x along a
// row of corners, y down the columns, z into the board (away from its
// printed side). The board's first inner corner is the one whose outside
// diagonal square is black; detected corners are put in that order
// (OrderBoardCorners, board_detector.h), so a
// board whose squares are not 180-degree symmetric (cols and rows of
// different parity, e.g. 9x6) has one pose, not two.
//
// Where the board is (BoardPlacement), its centre being the middle of the
// inner-corner grid, ((cols-1) s / 2, (rows-1) s / 2, 0) in the board frame:
//   on the canvas  (--board-on-canvas X,Y): lying flat on the canvas plane,
//                  centre at (X, Y, 0), printed side towards the viewer,
//                  rows along canvas +x, columns along canvas -y (the board
//                  reads normally for someone facing the canvas);
//   facing it      (--board-at X,Y,Z): parallel to the canvas at z = Z,
//                  printed side towards the canvas, rows along canvas -x,
//                  columns along -y: for cameras at the canvas looking out
//                  (the synthetic rig), the board reads normally for them.
// --board-rotation DEG turns the board about its centre, counter-clockwise
// about canvas +z (as seen by the viewer).
//
// Two modes, both run, one written:
//   joint (default)  the calibrated rig moved rigidly: one canvas_from_rig
//                    fitted (Levenberg-Marquardt, distorted reprojection) to
//                    every camera's corners, so relative poses and baseline
//                    stay those of the calibration; a camera without an
//                    image is carried along;
//   independent      each camera on its own: solvePnP (iterative), then
//                    solvePnPRefineLM; every camera needs an image.
// Each camera's reprojection RMS (px), its centre in the canvas frame, and
// the disagreement of the two modes (mm, degrees) are reported. The rig file
// (camera.h) is written atomically and read back with LoadRig first.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "calib/board_detector.h"
#include "server/base/rigid3.h"
#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

struct BoardPlacement {
  Eigen::Vector3d centre_in_canvas = Eigen::Vector3d::Zero();  // metres
  bool faces_canvas = false;  // false: on the canvas facing the viewer
  double rotation_deg = 0;    // about canvas +z
};

// canvas_from_board for a board placed so (header).
Rigid3d CanvasFromBoard(const BoardPlacement& placement, const BoardSpec& board);

struct ExtrinsicsOptions {
  std::string rig;     // cvbar rig file, or
  std::string stereo;  // stereo.yml (cameras "left", "right"): exactly one
  // "NAME=FILE" per camera, or plain files in the rig's camera order.
  std::vector<std::string> images;
  BoardSpec board;
  std::optional<Eigen::Vector2d> board_on_canvas;  // --board-on-canvas, or
  std::optional<Eigen::Vector3d> board_at;         // --board-at: exactly one
  double board_rotation_deg = 0;
  bool independent = false;  // write the independent result instead of the joint
  std::string out;           // rig.yaml, in the canvas frame
  // kInvalidArgument naming the flag.
  Status Check() const;
  BoardPlacement Placement() const;
};

// One camera's board corners (OpenCV order, distorted pixels).
struct ExtrinsicsView {
  int camera = 0;     // index into the rig
  std::string image;  // for messages
  std::vector<cv::Point2f> corners;
};

struct ExtrinsicsCamera {
  std::string name, image;           // image empty: no view (joint mode carried it)
  double rms_px = -1;                // written mode's reprojection RMS; -1: no view
  double independent_rms_px = -1;    // independent mode's
  Eigen::Vector3d centre_in_canvas;  // written mode's, metres
  double disagreement_m = -1;        // centre distance between modes; -1: no view
  double disagreement_deg = -1;      // rotation angle between modes
};

struct ExtrinsicsResult {
  Rig rig;                 // in the canvas frame: what is written
  Rig joint, independent;  // both modes (independent: only cameras with a view are meaningful)
  std::vector<ExtrinsicsCamera> cameras;
  double rms_px = 0;  // written mode, over all views
};

// Both modes from detected corners. kInvalidArgument when no camera has a
// view, or (independent) one lacks a view.
Result<ExtrinsicsResult> EstimateExtrinsics(const Rig& rig,
                                            const std::vector<ExtrinsicsView>& views,
                                            const BoardSpec& board, const BoardPlacement& placement,
                                            bool independent);

// The whole command: read the calibration, load and check each image
// (size, board), estimate, write options.out. One line naming the file or
// the camera on failure; nothing is written then.
Result<ExtrinsicsResult> RunExtrinsics(const ExtrinsicsOptions& options);

}  // namespace cvbar
