// The renderer sees plain structs; the generated protobuf stays in cvbar_proto,
// which cvbar_poseclient links privately.
#include "client/render/render_app.h"
#include "proto/cvbar.pb.h"
