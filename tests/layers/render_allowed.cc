// Control: the renderer sees every client layer below it.
#include "client/brick/brick_scheduler.h"
#include "client/gpu/vulkan_device.h"
#include "client/render/volume_renderer.h"
#include "client/view/viewport.h"
#include "client/volume/volume.h"
