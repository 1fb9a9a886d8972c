// The pose client library holds no command line: cvbar-pose's options and
// exit codes are cvbar_pose_app, so linking the client drags in no CLI.
#include "client/pose/pose_cli.h"
