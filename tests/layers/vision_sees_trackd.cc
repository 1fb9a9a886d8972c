// Pipeline code may not include the daemon above it.
#include "server/trackd/daemon.h"
#include "server/vision/tracker.h"
