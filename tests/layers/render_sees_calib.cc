// The renderer reads the canvas file (cvbar_canvas_file), never the
// calibration itself (Ceres, camera sources).
#include "calib/canvas_calibration.h"
#include "client/render/volume_renderer.h"
