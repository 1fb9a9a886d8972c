// The brick library is the store, writer and cache; cvbar-brick's command
// line (options, exit codes) is cvbar_brick_app over it.
#include "client/brick/brick_app.h"
