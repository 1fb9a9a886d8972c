// cvbar-calib: offline calibration tools (see calib_cli.h).
#include "calib/calib_cli.h"

int main(int argc, char** argv) { return cvbar::CalibMain(argc, argv); }
