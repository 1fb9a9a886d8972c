// cvbar-calib's command line and its one entry point.
//
//   cvbar-calib synthetic --out DIR [--scenario NAME] [--frames N] [--fps F]
//       exports the synthetic rig as an image sequence with its exact
//       calibration, a tracking config and ground truth (synthetic_export.h).
//   cvbar-calib extrinsics (--rig rig.yaml | --stereo stereo.yml) --images NAME=FILE,...
//       --board 9x6 --square 0.04 (--board-on-canvas X,Y | --board-at X,Y,Z)
//       [--board-rotation DEG] [--independent] --out rig.yaml
//       places the calibrated rig in the canvas frame (extrinsics.h).
//   cvbar-calib check-rig FILE
//       loads a rig file and prints each camera's centre and the baseline.
//   cvbar-calib camera --images GLOB --board 9x6 --square 0.025 [--model 5|rational8]
//       [--detector sb|classic] [--max-view-error PX] --out camera.yml [--report r.png]
//       calibrates one camera from chessboard images (camera_calibration.h).
//   cvbar-calib stereo --left GLOB --right GLOB --board 9x6 --square 0.025 [--model 5|rational8]
//       [--detector sb|classic] [--max-view-error PX] [--no-refine] --out stereo.yml
//       [--rig-out rig.yaml]
//       calibrates a camera pair from image pairs (stereo_calibration.h).
//
// Exit status: 0 ok, 1 the tool failed (one line naming the file), 2 bad
// usage (server/base/cli.h: "cvbar-calib: --frames: 'x' is not an integer
// (see --help)").
//
//   int main(int argc, char** argv) { return cvbar::CalibMain(argc, argv); }
#pragma once

namespace cvbar {

int CalibMain(int argc, const char* const* argv);

}  // namespace cvbar
