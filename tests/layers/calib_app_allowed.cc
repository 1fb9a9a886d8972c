// Control: the app sees its own header and the calibration below it.
#include "calib/calib_cli.h"
#include "calib/camera_calibration.h"
#include "calib/canvas_file.h"
