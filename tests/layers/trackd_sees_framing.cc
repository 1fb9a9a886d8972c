// The daemon links cvbar_net, which links cvbar_proto privately: no leak.
#include "proto/framing.h"
#include "server/trackd/daemon.h"
