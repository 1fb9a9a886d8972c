// Control: everything cvbar_trackd links is visible to its sources.
#include "server/base/status.h"
#include "server/net/pose_service.h"
#include "server/sim/synthetic_rig.h"
#include "server/sources/frame_source.h"
#include "server/trackd/daemon.h"
#include "server/vision/tracker.h"
