// Control: the app sees its own header and the pose client below it.
#include "client/pose/clock_sync.h"
#include "client/pose/pose_cli.h"
#include "client/pose/pose_client.h"
