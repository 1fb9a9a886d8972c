// cvbar-render: headless Vulkan stereo direct volume renderer (see render_app.h).
#include "client/render/render_app.h"

int main(int argc, char** argv) { return cvbar::RenderAppMain(argc, argv); }
