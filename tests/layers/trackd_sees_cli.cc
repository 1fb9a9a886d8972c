// The daemon library holds no command line: cvbar-trackd's options, signal
// handlers and exit codes are cvbar_trackd_app, over it.
#include "server/trackd/trackd_cli.h"
