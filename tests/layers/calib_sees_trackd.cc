// Calibration never sees the daemon (it runs on the capture PC beside it).
#include "calib/rig_calibration.h"
#include "server/trackd/daemon.h"
