// Control: the app sees its own header and the brick library below it.
#include "client/brick/brick_app.h"
#include "client/brick/brick_cache.h"
#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
