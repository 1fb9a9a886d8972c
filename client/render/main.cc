// cvbar-render: headless Vulkan stereo direct volume renderer (see render_app.h).
#include <cstdio>

#include "client/render/render_app.h"
#include "server/base/log.h"

int main(int argc, char** argv) {
  cvbar::InitLogFromEnv();
  cvbar::Result<cvbar::RenderAppOptions> options = cvbar::ParseRenderAppArgs(argc, argv);
  if (!options.ok()) {
    std::fprintf(stderr, "cvbar-render: %s\n", options.status().message().c_str());
    return 2;
  }
  if (options->help) {
    std::fputs(cvbar::RenderAppUsage().c_str(), stdout);
    return 0;
  }
  return cvbar::RunRenderApp(*options);
}
