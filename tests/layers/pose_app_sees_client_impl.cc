// PoseClient::Impl stays inside cvbar_poseclient: the library's users (the
// cvbar-pose app, the renderer) see pose_client.h, never its internals.
#include "client/pose/pose_client_impl.h"
