// The calibration library holds no command line: cvbar-calib's subcommands,
// options and exit codes are cvbar_calib_app, over it.
#include "calib/calib_cli.h"
