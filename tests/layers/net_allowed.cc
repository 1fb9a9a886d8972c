// Control: cvbar_net sees the wire protocol it links privately.
#include "proto/cvbar.pb.h"
#include "proto/framing.h"
#include "server/net/pose_server.h"
