// Control: a test sees the test helpers and the libraries it links.
#include "tests/vision/tracker_scenes.h"
