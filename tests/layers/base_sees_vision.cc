// Base code may not include the pipeline (cvbar_base links no cvbar layer).
#include "server/base/status.h"
#include "server/vision/tracker.h"
