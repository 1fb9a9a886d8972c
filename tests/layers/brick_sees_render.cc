// The brick layer sits below the renderer: it never sees a volume source.
#include "client/brick/brick_cache.h"
#include "client/render/volume_source.h"
