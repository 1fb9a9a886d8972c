// The simulated rig sits below the frame sources that use it.
#include "server/sim/synthetic_rig.h"
#include "server/sources/frame_source.h"
