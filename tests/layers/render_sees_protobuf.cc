// The renderer sees plain structs; the generated protobuf stays in cvbar_proto,
// which cvbar_poseclient links privately.
#include "client/render/pose_input.h"
#include "client/render/volume_renderer.h"
#include "proto/cvbar.pb.h"
