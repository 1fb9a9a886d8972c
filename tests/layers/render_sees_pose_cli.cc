// The renderer links the pose client, not the cvbar-pose command line.
#include "client/pose/pose_cli.h"
