// Control: the app sees its own header and the daemon below it.
#include "server/trackd/config.h"
#include "server/trackd/daemon.h"
#include "server/trackd/trackd_cli.h"
