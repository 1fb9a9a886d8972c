// The pose client talks to the server over the wire only.
#include "client/pose/pose_client.h"
#include "server/net/pose_server.h"
