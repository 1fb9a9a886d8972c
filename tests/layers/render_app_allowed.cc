// Control: the app sees its own header, the renderer and the pose client.
#include "client/pose/pose_client.h"
#include "client/render/render_app.h"
#include "client/render/volume_renderer.h"
