// The renderer library holds no command line: cvbar-render's options, render
// loop, signals and exit codes are cvbar_render_app, over it.
#include "client/render/render_app.h"
