// Libraries never include test helpers.
#include "server/sources/frame_source.h"
#include "tests/vision/tracker_scenes.h"
